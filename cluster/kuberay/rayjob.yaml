# One training run as a RayJob (KubeRay >= 1.5.1, ray.io/v1): KubeRay creates the cluster
# below, waits for it, runs `ray job submit` from a submitter pod, and deletes the cluster
# when the job ends.
#
#   kubectl apply -f cluster/kuberay/rayjob.yaml
#   kubectl get rayjob rapolicy-train                         # job status, deployment status
#   kubectl port-forward svc/rapolicy-train-head-svc 8265:8265   # dashboard while it runs
#
# Code: a RayJob cannot upload a local working dir (the submitter runs in the cluster, not
# here). The code is in the image (workingDir below is the repository root); the other way
# is a zip of the tree at a URI every pod can fetch, in runtimeEnvYAML:
#   working_dir: "https://example.com/rapolicy-ray-<commit>.zip"   (or s3://..., gs://...)
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: rapolicy-train
spec:
  # K8sJobMode: a submitter pod splices this line, unquoted, into its own shell command
  # (`ray job submit ... -- <entrypoint> ; fi ; ...`): no ; & | $ or quotes in it, or they
  # act in the submitter pod. Every flag exists in jobs/train.py (the test parses it).
  #   --mlflow-uri: a tracking server, literal (MLFLOW_TRACKING_URI in the driver's env would
  #     do too; without either it logs to sqlite under the run root, unsafe on a network
  #     volume), and a $VAR here would be expanded in the submitter pod.
  #   --learner-workers 2 --use-gpu: TorchTrainer workers, 1 CPU + 1 GPU each (NCCL); the
  #     worker count must divide the batch (112).
  #   --rollout-actors 4: one RolloutActor (simulated robot) each.
  #   --rollout-resources sim=1: each on a cpu-rollout pod (they advertise `sim`; quote-free form).
  entrypoint: >-
    python jobs/train.py --task plug-charger --preset default --budget-minutes 20
    --learner-workers 2 --use-gpu --rollout-actors 4 --rollout-resources sim=1
    --mlflow-uri http://mlflow.mlflow.svc.cluster.local:5000
    --experiment rapolicy-cluster --quiet
  runtimeEnvYAML: |
    env_vars:
      # The run root on an object store (docs/CLUSTER.md "Run root on an object store"): sealed
      # replay shards, the run record, checkpoints and MLflow artefacts outlive any pod. Each
      # node works in a local copy under ~/.cache/rapolicy/staging. The pods reach the bucket
      # through their service account's role (IRSA on EKS, workload identity on GKE), never
      # keys in this file. A second run of the same task needs its own --run-dir under it: a
      # run root that already holds replay is refused. (A shared volume, /mnt/shared/...,
      # works as well.)
      RAPOLICY_RUN_ROOT: s3://YOUR-BUCKET/rapolicy-runs
  submissionMode: K8sJobMode
  # Delete the RayCluster when the job ends, after 10 minutes for `kubectl logs`.
  # The results stay on the shared volume and in MLflow.
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  # No retries: a retry starts a new cluster on the same run directory, whose replay is
  # already there and is refused.
  backoffLimit: 0
  # A 3-hour cap on the whole job: SFT start, encoder pretraining (first run only), the
  # 20-minute online budget and the final evaluation. Raise it if your nodes are slower.
  activeDeadlineSeconds: 10800
  # The same cluster as cluster/kuberay/raycluster.yaml (tests/test_cluster_kuberay.py
  # checks that they are equal).
  rayClusterSpec:
    # KubeRay picks the submitter command and the auth set-up by this; keep it equal to the image's Ray.
    rayVersion: "2.61.0"
    # Ray 2.61 defaults to token auth (`ray start` refuses to start without a token). KubeRay
    # generates a Secret with a random token and sets RAY_AUTH_MODE / RAY_AUTH_TOKEN in every
    # Ray container (and a RayJob's submitter).
    authOptions:
      mode: token
    # The Ray autoscaler (a sidecar of the head) scales the worker groups between min and max.
    enableInTreeAutoscaling: true
    autoscalerOptions:
      upscalingMode: Default
      # An idle GPU pod holds a GPU node: give it back after 10 minutes.
      idleTimeoutSeconds: 600
    headGroupSpec:
      # Security: ClusterIP only, never LoadBalancer or NodePort. The job API on 8265 runs
      # arbitrary code; reach it with `kubectl port-forward`. No Ingress either.
      serviceType: ClusterIP
      enableIngress: false
      rayStartParams:
        # "0": Ray schedules no CPU tasks or train workers on the head. The job driver still
        # runs here (SFT start, final evaluation), and so may the zero-CPU actors (replay,
        # weight store, coordinator, rollout), hence the head's 4 CPUs below.
        num-cpus: "0"
        # 0.0.0.0 inside the pod network, not 127.0.0.1: the KubeRay operator polls job status
        # and a RayJob's submitter pod calls `ray job submit` through the head Service. Who can
        # reach it is decided by the ClusterIP Service above (in-cluster only) and the token.
        dashboard-host: "0.0.0.0"
        # Below the /dev/shm sizeLimit (4Gi): with a smaller /dev/shm Ray would put the object
        # store on disk. Ray's default (30% of the memory limit) would not fit.
        object-store-memory: "3000000000"
      template:
        spec:
          containers:
            - name: ray-head
              # Code and dependencies are baked in (Dockerfile in docs/CLUSTER.md): a RayJob
              # cannot upload a local working dir.
              image: registry.example.com/rapolicy-ray:0.1.0
              imagePullPolicy: IfNotPresent
              # The repository root inside the image: `ray start` runs here, so the job driver's
              # relative `jobs/train.py` resolves against it.
              workingDir: /home/ray/rapolicy-ray
              env: &ray_env
                # Headless MuJoCo through Mesa's EGL (README "Set-up").
                - name: MUJOCO_GL
                  value: egl
                - name: PYOPENGL_PLATFORM
                  value: egl
              ports:
                - containerPort: 6379
                  name: gcs-server
                - containerPort: 8265
                  name: dashboard
                - containerPort: 10001
                  name: client
              resources:
                # requests == limits: Guaranteed QoS, and Ray reads its resources from the limits.
                requests:
                  cpu: "4"
                  memory: 16Gi
                limits:
                  cpu: "4"
                  memory: 16Gi
              volumeMounts: &ray_mounts
                - name: dshm
                  mountPath: /dev/shm
                - name: shared
                  mountPath: /mnt/shared
          volumes: &ray_volumes
            # /dev/shm is Ray's object store; a container's default is 64 MiB. What passes
            # through it: actor weights (about 7.3 MB per copy; the current version, the publish
            # in flight, one per rollout actor on an older version) and replay batches (about
            # 5 MB per update group): under 100 MB. 4Gi holds the 3 GB object store with room to
            # spare. Memory-backed: its pages count against the container's memory limit.
            - name: dshm
              emptyDir:
                medium: Memory
                sizeLimit: 4Gi
            # Run root shared by every pod (ReadWriteMany, e.g. EFS / Filestore / NFS; create the
            # claim first, docs/CLUSTER.md): rollout and train workers load the SFT checkpoint
            # from the driver's path, the replay actor writes shards wherever it lands, and Ray
            # Train needs shared storage on more than one node.
            - name: shared
              persistentVolumeClaim:
                claimName: rapolicy-shared
    workerGroupSpecs:
      - groupName: gpu-learner
        # 0 to 2: no GPU node is paid for until the learner asks for a GPU (use_gpu); one
        # TorchTrainer worker per pod.
        replicas: 0
        minReplicas: 0
        maxReplicas: 2
        rayStartParams:
          # CPU and GPU counts come from the container limits (KubeRay passes them to ray start).
          object-store-memory: "3000000000"
        template:
          spec:
            containers:
              - name: ray-worker
                image: registry.example.com/rapolicy-ray:0.1.0
                imagePullPolicy: IfNotPresent
                workingDir: /home/ray/rapolicy-ray
                env: *ray_env
                resources:
                  # Sized for a 4 vCPU / 16 GiB / 1 GPU node (g5.xlarge) after system reservations.
                  # Extended resources (nvidia.com/gpu) must have requests == limits.
                  requests:
                    cpu: "3"
                    memory: 12Gi
                    nvidia.com/gpu: "1"
                  limits:
                    cpu: "3"
                    memory: 12Gi
                    nvidia.com/gpu: "1"
                volumeMounts: *ray_mounts
            volumes: *ray_volumes
            # GPU node pools are usually tainted so that only GPU pods land there.
            tolerations:
              - key: nvidia.com/gpu
                operator: Exists
                effect: NoSchedule
      - groupName: cpu-rollout
        # At least 1: rollout actors ask for `sim` (below) but no CPU; the autoscaler adds a pod
        # when more robots are asked for than the pods advertise, or for CPU-only learner workers.
        replicas: 1
        minReplicas: 1
        maxReplicas: 4
        rayStartParams:
          object-store-memory: "3000000000"
          # Simulated robots per pod (16 CPUs at about 2 each: physics, EGL rendering, the frozen
          # encoder). The job asks for one per RolloutActor (`--rollout-resources sim=1`), which keeps
          # rollout off the head and the GPU pods. KubeRay wants this JSON string in double quotes.
          resources: '"{\"sim\": 8}"'
        template:
          spec:
            containers:
              - name: ray-worker
                image: registry.example.com/rapolicy-ray:0.1.0
                imagePullPolicy: IfNotPresent
                workingDir: /home/ray/rapolicy-ray
                env: *ray_env
                resources:
                  # Sized for a 16 vCPU / 32 GiB node (c6i.4xlarge) after system reservations.
                  requests:
                    cpu: "14"
                    memory: 26Gi
                  limits:
                    cpu: "14"
                    memory: 26Gi
                volumeMounts: *ray_mounts
            volumes: *ray_volumes
