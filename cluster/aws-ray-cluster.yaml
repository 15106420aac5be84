# Ray cluster launcher config for AWS: one head that schedules nothing, a GPU
# group for the learner and a CPU group for rollout / simulation.
#
#   ray up cluster/aws-ray-cluster.yaml        # run from the repository root (file_mounts uses ".")
#   ray dashboard cluster/aws-ray-cluster.yaml # SSH tunnel: http://127.0.0.1:8265 on this machine
#   ray job submit --address http://127.0.0.1:8265 --working-dir . -- python jobs/train.py ...
#   ray down cluster/aws-ray-cluster.yaml
#
# Step by step, resource mapping and /dev/shm arithmetic: docs/CLUSTER.md.
# Checked offline (Ray's own schema + structure) by tests/test_cluster_aws.py.

cluster_name: rapolicy

# Upper bound on worker nodes of all groups together; must be >= the sum of min_workers.
max_workers: 6
upscaling_speed: 1.0
# An idle GPU node costs money: give it back after 10 idle minutes (the learner keeps it busy while it runs).
idle_timeout_minutes: 10

# Ray 2.61 defaults to token authentication (`ray start` refuses to start without a
# token). `ray up` ships this machine's ~/.ray/auth_token (creating it if missing) and sets
# RAY_AUTH_MODE=token on every node; `ray job submit` here sends the same token, and the
# job API rejects requests without it.
auth_mode: token

provider:
  type: aws
  region: us-west-2
  availability_zone: us-west-2a,us-west-2b
  # Terminate instead of stop: a stopped node still pays for its EBS volume and keeps stale state.
  cache_stopped_nodes: false
  # Security: no `security_group` block here on purpose. Ray's default group allows
  # traffic inside the cluster and SSH (22) from anywhere, nothing else: the dashboard /
  # job API (8265) is reachable only through the SSH tunnel of `ray dashboard`. Never add
  # an IpPermissions rule for 8265. To restrict SSH to your own address, pre-create a
  # group and put its id in each node_config as SecurityGroupIds.

auth:
  # The user of the AWS Deep Learning AMIs (the host; inside the container it is `ray`).
  ssh_user: ubuntu

# Every setup and start command runs inside this container.
docker:
  # The Ray image of the pinned release (pyproject: ray==2.61.0, Python >= 3.11).
  # CPU flavour for head and CPU workers; the GPU group overrides it below.
  image: rayproject/ray:2.61.0-py311-cpu
  container_name: ray_container
  pull_before_run: true
  run_options:
    # /dev/shm is Ray's object store. Docker's default is 64 MiB; when /dev/shm is smaller
    # than the object store, Ray moves it to /tmp on disk with only a warning. 4 GiB holds the
    # 3 GB object store set in the start commands below with 1.3 GB to spare (Ray's own
    # small files and anything else using shared memory). What passes through it: the
    # actor weights (about 7.3 MB float32 per copy: the WeightStore's current version, the
    # publish argument in flight, one copy per rollout actor still on an older version)
    # and replay batches (25 batches x 112 rows x about 1.6-1.8 KB, about 5 MB per update
    # group). Under 100 MB in all; the rest is headroom. Arithmetic: docs/CLUSTER.md.
    - --shm-size=4g
    # Headless MuJoCo rendering through Mesa's EGL (README "Set-up"). docker exec, which
    # runs `ray start`, inherits these, so every Ray worker process sees them.
    - -e MUJOCO_GL=egl
    - -e PYOPENGL_PLATFORM=egl
    # The shared run root (see initialization_commands): jobs/train.py writes the run
    # directory, the replay shards and the Train checkpoints under $RAPOLICY_RUN_ROOT.
    - -v /mnt/shared:/mnt/shared
    # A hard limit high enough for `ulimit -n 65536` in the start commands.
    - --ulimit nofile=65536:65536

# Run on each host before Docker starts.
initialization_commands:
  # All nodes must see the same run root: the rollout and train workers load the SFT
  # checkpoint from the driver's path, the replay actor writes shards wherever it lands,
  # and Ray Train needs shared storage_path on more than one node. Two ways:
  # - an S3 run root (docs/CLUSTER.md "Run root on an object store"): submit with
  #   RAPOLICY_RUN_ROOT=s3://YOUR-BUCKET/rapolicy-runs; every node then needs the bucket
  #   through its instance profile (the launcher gives only the head one, ray-autoscaler-v1;
  #   set IamInstanceProfile on the worker types below), never keys in this file;
  # - a shared filesystem mounted at /mnt/shared on every node (EFS, below).
  # With neither, the run root is a local directory per node and a run works on one node.
  - sudo mkdir -p /mnt/shared && sudo chmod 1777 /mnt/shared
  # Shared storage (EFS): create a file system in the cluster's VPC, allow NFS (2049) from
  # the Ray security group, then uncomment (fs-XXXXXXXX is yours):
  # - sudo apt-get install -y nfs-common
  # - sudo mount -t nfs4 -o nfsvers=4.1 fs-XXXXXXXX.efs.us-west-2.amazonaws.com:/ /mnt/shared

# The working tree, synced once at `ray up` to install the package and its pinned
# dependencies. Each job still ships its own copy of the code with --working-dir.
file_mounts:
  ~/rapolicy-ray: .
# .gitignore keeps .venv (2+ GB), runs/ and mlruns/ off the wire.
rsync_filter:
  - .gitignore
rsync_exclude:
  - "**/.git"
  - "**/.git/**"

# Empty on purpose: the defaults' setup_commands install a Ray dev wheel. Each node type's
# list below is complete, because torch must be installed before the package.
setup_commands: []

head_setup_commands:
  # README's EGL packages (libEGL + Mesa's software renderer) for MUJOCO_GL=egl.
  - &apt_egl >-
    sudo apt-get update -qq &&
    sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libopengl0 libegl-mesa0 libgl1-mesa-dri
  # The head's autoscaler launches workers through boto3.
  - pip install -q 'boto3>=1.4.8'
  # torch first and pinned, from the CPU index: otherwise `pip install -e` resolves
  # torch==2.13.0 from PyPI, whose Linux wheel is the multi-GB CUDA build.
  - &torch_cpu pip install -q torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
  - &install_package pip install -q -e ~/rapolicy-ray
  # torchvision beside this torch breaks `import transformers` (RESEARCH.md); no-op if absent.
  - &no_torchvision pip uninstall -y -q torchvision

# The CPU group's list (the GPU group overrides it).
worker_setup_commands:
  - *apt_egl
  - *torch_cpu
  - *install_package
  - *no_torchvision

head_start_ray_commands:
  - ray stop
  # --dashboard-host=127.0.0.1: the dashboard and job API listen on loopback only (the
  # defaults use 0.0.0.0); `ray dashboard` reaches them through SSH. --net=host makes the
  # container's loopback the host's. --object-store-memory: fixed below --shm-size above
  # (Ray's default, 30% of RAM, would exceed 4 GiB on these instances and spill to /tmp).
  - >-
    ulimit -n 65536;
    ray start --head --port=6379 --object-manager-port=8076
    --autoscaling-config=~/ray_bootstrap_config.yaml
    --dashboard-host=127.0.0.1 --object-store-memory=3000000000

worker_start_ray_commands:
  - ray stop
  - >-
    ulimit -n 65536;
    ray start --address=$RAY_HEAD_IP:6379 --object-manager-port=8076
    --object-store-memory=3000000000

head_node_type: head

available_node_types:
  head:
    # CPU 0: Ray schedules no CPU tasks or train workers here. The job driver still runs
    # here (Ray Jobs put it on the head unless --entrypoint-num-cpus is given), and it runs
    # the SFT start and the final evaluation (MuJoCo + rendering), hence 8 vCPUs.
    # Zero-CPU actors (replay, weight store, coordinator, rollout) may also land here.
    resources: {CPU: 0}
    node_config:
      InstanceType: m6i.2xlarge  # 8 vCPU, 32 GiB
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 200  # GiB: the Ray image, torch and the run outputs

  gpu_learner:
    # The learner's TorchTrainer workers when run with use_gpu (ScalingConfig asks GPU 1 +
    # CPU 1 per worker). Listed explicitly so the autoscaler needs no AWS lookup to know them.
    resources: {CPU: 4, GPU: 1}
    # 0: no GPU node is paid for until something asks for a GPU.
    min_workers: 0
    # One learner worker per node (g5.xlarge has one A10G); --learner-workers up to 2 here.
    max_workers: 2
    docker:
      # The CUDA flavour of the same Ray release; the host AMI provides the NVIDIA driver.
      worker_image: rayproject/ray:2.61.0-py311-gpu
      worker_run_options:
        # Explicit GPU access; Ray also adds --runtime=nvidia when it finds that runtime.
        - --gpus all
    worker_setup_commands:
      - *apt_egl
      # Plain PyPI: its Linux torch==2.13.0 wheel is the CUDA build (CUDA libraries come
      # as nvidia-* wheels; only the host driver must be new enough).
      - pip install -q torch==2.13.0
      - *install_package
      - *no_torchvision
    node_config:
      InstanceType: g5.xlarge  # 4 vCPU, 16 GiB, 1 x NVIDIA A10G (24 GB)
      # For an S3 run root: a profile whose role may read and write the bucket.
      # IamInstanceProfile: {Arn: "arn:aws:iam::ACCOUNT-ID:instance-profile/rapolicy-runs"}
      # Ray's default AMI (Deep Learning AMI, Ubuntu 18.04, V71.0) carries an old NVIDIA
      # driver; set a current "Deep Learning Base GPU AMI (Ubuntu 22.04)" id for the region
      # whose driver supports the CUDA release torch 2.13's wheel is built for:
      # ImageId: ami-...
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 200  # GiB: the CUDA image and torch's CUDA wheels are large

  cpu_rollout:
    # Rollout and simulation (MuJoCo + EGL rendering, the frozen encoder) and CPU-only
    # learner workers (ScalingConfig resources_per_worker CPU 1 each). sim: simulated robots
    # per node (16 vCPU at about 2 each); `--rollout-resources sim=1` puts one RolloutActor on
    # each, off the head and the GPU nodes, and more robots than the nodes advertise make the
    # autoscaler add a node.
    resources: {CPU: 16, sim: 8}
    # 1: keep one node up, so the first robots need not wait for a node to boot.
    min_workers: 1
    max_workers: 4
    node_config:
      InstanceType: c6i.4xlarge  # 16 vCPU, 32 GiB
      # For an S3 run root: a profile whose role may read and write the bucket.
      # IamInstanceProfile: {Arn: "arn:aws:iam::ACCOUNT-ID:instance-profile/rapolicy-runs"}
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 100  # GiB: CPU image and CPU torch only
