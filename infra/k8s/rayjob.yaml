# A one-off batch as a KubeRay RayJob: `unimo run` as the driver against the cluster above
# (clusterSelector), recording into the shared PostgreSQL like the long-running control plane does.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: unimo-batch
spec:
  clusterSelector: {ray.io/cluster: unimo}
  entrypoint: unimo run --prompts 1000 --candidates 2
  runtimeEnvYAML: |
    env_vars:
      UNIMO_DATABASE_URL: postgresql+psycopg://unimo:unimo@unimo-postgres:5432/unimo
      UNIMO_ARTIFACTS_URL: /data/artifacts
      UNIMO_DATASET_DIR: /data/dataset
      UNIMO_RAY_ADDRESS: auto
      UNIMO_STAGE_RESOURCES: '{"generating": {"resources": {"gpu_generation": 1}}, "tracking": {"num_gpus": 1, "resources": {"gpu_tracking": 1}, "max_concurrency": 8}}'
  submitterPodTemplate:  # the token of the cluster (Ray token authentication, infra/k8s/raycluster.yaml)
    spec:
      restartPolicy: Never
      containers:
        - name: ray-job-submitter
          image: unimo:latest
          env:
            - {name: RAY_AUTH_MODE, value: token}
            - name: RAY_AUTH_TOKEN
              valueFrom: {secretKeyRef: {name: unimo-ray-token, key: token}}
  shutdownAfterJobFinishes: false
  ttlSecondsAfterFinished: 3600
