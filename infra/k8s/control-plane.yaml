# The long-running control plane (API, dashboard, dispatcher) as a Deployment, a Ray driver of the
# RayCluster "unimo"; PostgreSQL is expected as the service unimo-postgres (any managed one will do).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: unimo-control-plane
spec:
  replicas: 1  # on PostgreSQL more may run side by side: claims use SELECT … FOR UPDATE SKIP LOCKED
  selector: {matchLabels: {app: unimo-control-plane}}
  template:
    metadata: {labels: {app: unimo-control-plane}}
    spec:
      containers:
        - name: api
          image: unimo:latest
          command: [unimo, serve, --host, 0.0.0.0, --port, "8000"]
          ports: [{containerPort: 8000}]
          env:
            - {name: UNIMO_DATABASE_URL, value: "postgresql+psycopg://unimo:unimo@unimo-postgres:5432/unimo"}
            - {name: UNIMO_ARTIFACTS_URL, value: /data/artifacts}
            - {name: UNIMO_DATASET_DIR, value: /data/dataset}
            - {name: UNIMO_RAY_ADDRESS, value: "ray://unimo-head-svc:10001"}
            - name: UNIMO_STAGE_RESOURCES
              value: '{"generating": {"resources": {"gpu_generation": 1}}, "tracking": {"num_gpus": 1, "resources": {"gpu_tracking": 1}, "max_concurrency": 8}}'
            # What batches may name: weights on the shared volume; endpoints (with their keys) from a Secret.
            - {name: UNIMO_MODELS, value: '{"wan22": {"wan22": "/data/weights/Wan2.2-I2V-A14B"}}'}
            - name: UNIMO_ENDPOINTS
              valueFrom: {secretKeyRef: {name: unimo-endpoints, key: endpoints.json, optional: true}}
            # A Ray driver of a cluster with token authentication (infra/k8s/raycluster.yaml).
            - {name: RAY_AUTH_MODE, value: token}
            - name: RAY_AUTH_TOKEN
              valueFrom: {secretKeyRef: {name: unimo-ray-token, key: token}}
            # Reads need a key too when the API is reachable beyond the cluster.
            - {name: UNIMO_REQUIRE_KEYS_FOR_READS, value: "true"}
          readinessProbe: {httpGet: {path: /api/v1/health, port: 8000}}
          volumeMounts: [{name: data, mountPath: /data}]
      volumes: [{name: data, persistentVolumeClaim: {claimName: unimo-data}}]
---
apiVersion: v1
kind: Service
metadata:
  name: unimo
spec:
  selector: {app: unimo-control-plane}
  ports: [{port: 8000, targetPort: 8000}]
