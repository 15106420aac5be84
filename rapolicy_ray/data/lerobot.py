"""Recorded episodes as a LeRobotDataset (format v3.0), written and checked with pyarrow alone.

LeRobot itself cannot be installed beside this project's pins (docs/INTEROP.md), so this module speaks the
format, as LeRobot v0.6.1 writes it (``CODEBASE_VERSION = "v3.0"``)::

    ROOT/meta/info.json                           fps, features {dtype, shape, names}, totals, paths
    ROOT/meta/stats.json                          min, max, mean, std, count, quantiles per feature
    ROOT/meta/tasks.parquet                       index ``task`` (the instruction), column ``task_index``
    ROOT/meta/episodes/chunk-000/file-000.parquet one row per episode: length, frame ranges, its data file
    ROOT/data/chunk-000/file-000.parquet          the frames of up to EPISODES_PER_FILE episodes

A demo directory's columns map to features as ``FEATURES`` says; images are embedded PNG
(``dtype: "image"``, a struct of bytes and path, as Hugging Face datasets stores them). What the format has
no field for (seed, expert noise, action limits) travels in ``meta/rapolicy.json``, which LeRobot ignores.
"""

from __future__ import annotations

import io
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from PIL import Image

from ..core.paths import read_json_file

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
EPISODES_PER_FILE = 50
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
#: Demo column -> LeRobot feature (what ``export`` writes and ``import`` reads back).
FEATURES = {"proprio": "observation.state", "state": "observation.environment_state",
            "wrist_rgb": "observation.images.wrist", "scene_rgb": "observation.images.scene", "action": "action"}
ACTION_NAMES = ["dx", "dy", "dz", "dyaw", "gripper"]
#: Columns LeRobot adds to every frame.
INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)


@contextmanager
def new_directory(out: Path):
    """A temporary directory beside ``out``, renamed to ``out`` when the block completes, removed if it fails:
    a crash or a refusal leaves no half-written tree, and an existing non-empty ``out`` is refused untouched."""
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} already exists and is not empty; pass a new --out (nothing was changed)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def png(frame: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(frame).save(out, format="PNG")
    return out.getvalue()


def unpng(data: bytes, where: str) -> np.ndarray:
    try:
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    except Exception as e:  # PIL raises several kinds for bytes that are not an image
        raise ValueError(f"{where}: not a readable PNG image ({e})") from e


def image_column(frames: np.ndarray) -> pa.StructArray:
    """Frames (N, S, S, 3) as Hugging Face's image struct {bytes, path}."""
    return pa.StructArray.from_arrays([pa.array([png(f) for f in frames], pa.binary()),
                                       pa.array([None] * len(frames), pa.string())], names=["bytes", "path"])


def feature_stats(values: np.ndarray, image: bool) -> dict:
    """LeRobot's per-feature statistics: per dimension, or per channel in [0, 1] shaped (3, 1, 1) for images."""
    if image:
        x = values.reshape(-1, 3).astype(np.float64) / 255.0
        shape = (3, 1, 1)
    else:
        x = values.reshape(len(values), -1).astype(np.float64)
        shape = (x.shape[1],)
    stats = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0)}
    stats.update({f"q{int(round(q * 100)):02d}": np.quantile(x, q, axis=0) for q in QUANTILES})
    out = {k: v.reshape(shape).tolist() for k, v in stats.items()}
    out["count"] = [int(len(values))]
    return out


def read_json(path, what: str) -> dict:
    if not path.exists():
        raise FileNotFoundError(f"{path.parent.parent} is not a LeRobot v3.0 dataset: {what} "
                                f"{path.relative_to(path.parent.parent)} is missing")
    return read_json_file(path, "the dataset's metadata is damaged: export or download it again")


def read_parquet(path) -> pa.Table:
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: the dataset's meta points at a file that is not there")
    try:
        return pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise ValueError(f"{path} is not a readable parquet file ({e}); re-export or re-download the dataset") from e


def episode_files(root) -> list:
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root} is not a LeRobot v3.0 dataset: no meta/episodes/chunk-*/file-*.parquet")
    return files


def check_dataset(root) -> dict:
    """The structure LeRobot v3.0 promises, checked: ValueError naming every problem; else the info dict.

    Totals match the files, episodes' frame ranges are contiguous and cover every frame once, each frame's
    episode, frame and global indices agree with them, timestamps are frame_index / fps, every feature is a
    data column and has statistics.
    """
    info = read_json(root / "meta" / "info.json", "the meta file")
    stats = read_json(root / "meta" / "stats.json", "the meta file")
    problems = []
    if info.get("codebase_version") != CODEBASE_VERSION:
        problems.append(f"codebase_version {info.get('codebase_version')!r}, this reads {CODEBASE_VERSION!r}")
    tasks = read_parquet(root / "meta" / "tasks.parquet")
    if tasks.column("task_index").to_pylist() != list(range(info.get("total_tasks", -1))):
        problems.append(f"meta/tasks.parquet: task_index is not 0..{info.get('total_tasks')} - 1")
    eps = pa.concat_tables([read_parquet(f) for f in episode_files(root)]).sort_by("episode_index")
    index, start, stop = (eps.column(k).to_numpy() for k in ("episode_index", "dataset_from_index",
                                                               "dataset_to_index"))
    if list(index) != list(range(info.get("total_episodes", -1))):
        problems.append(f"episode_index is not 0..{info.get('total_episodes')} - 1")
    if len(start) and (start[0] != 0 or np.any(start[1:] != stop[:-1]) or stop[-1] != info.get("total_frames")):
        problems.append("episodes' frame ranges are not contiguous from 0 to total_frames")
    if np.any(eps.column("length").to_numpy() != stop - start):
        problems.append("an episode's length differs from its frame range")
    files = sorted({(c, f) for c, f in zip(eps.column("data/chunk_index").to_pylist(),
                                           eps.column("data/file_index").to_pylist())})
    data = pa.concat_tables([read_parquet(root / DATA_PATH.format(chunk_index=c, file_index=f)) for c, f in files])
    n = data.num_rows
    if n != info.get("total_frames"):
        problems.append(f"{n} frames in data/, total_frames says {info.get('total_frames')}")
    problems += _frame_problems(data, start, stop, float(info.get("fps", 0)))
    for name in info.get("features", {}):
        if name not in data.column_names:
            problems.append(f"feature {name!r} is not a column of the data files")
        if name not in stats or not {"min", "max", "mean", "std", "count"} <= set(stats[name]):
            problems.append(f"meta/stats.json has no min/max/mean/std/count for feature {name!r}")
    if problems:
        raise ValueError(f"{root} is not a valid LeRobot v3.0 dataset: " + "; ".join(problems))
    return info


def _frame_problems(data: pa.Table, start: np.ndarray, stop: np.ndarray, fps: float) -> list[str]:
    need = [k for k in INDEX_FEATURES if k not in data.column_names]
    if need:
        return [f"data files lack the columns {need}"]
    idx, ep, frame = (data.column(k).to_numpy() for k in ("index", "episode_index", "frame_index"))
    out = []
    if np.any(idx != np.arange(len(idx))):
        out.append("index is not 0..total_frames - 1 in file order")
    want_ep = np.repeat(np.arange(len(start)), stop - start) if len(start) else np.zeros(0, int)
    if len(want_ep) != len(ep) or np.any(ep != want_ep):
        out.append("a frame's episode_index disagrees with the episodes' frame ranges")
    elif np.any(frame != np.arange(len(frame)) - np.repeat(start, stop - start)):
        out.append("frame_index does not count 0, 1, ... within each episode")
    if not fps > 0:
        out.append(f"fps {fps} is not positive")
    elif not np.allclose(data.column("timestamp").to_numpy(), frame / fps, atol=1e-4):
        out.append("timestamp is not frame_index / fps")
    return out
