# KubeRay RayCluster for unimo: a head (no work scheduled on it) and three autoscaled worker groups.
# GPU groups advertise custom resources that the stage resource settings pin work to
# (UNIMO_STAGE_RESOURCES, see infra/k8s/control-plane.yaml).
# Ray's ports accept only callers with the cluster's token (Ray token authentication): every Ray container
# and every driver reads it from the Secret unimo-ray-token (make one: kubectl create secret generic
# unimo-ray-token --from-literal=token=$(openssl rand -hex 32)). Keep the pods' network private as well.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: unimo
spec:
  rayVersion: "2.61.0"
  enableInTreeAutoscaling: true
  autoscalerOptions: {upscalingMode: Default, idleTimeoutSeconds: 300}
  headGroupSpec:
    rayStartParams: {num-cpus: "0", dashboard-host: "0.0.0.0"}
    template:
      spec:
        containers:
          - name: ray-head
            image: unimo:latest
            env: [{name: RAY_AUTH_MODE, value: token}, {name: RAY_AUTH_TOKEN, valueFrom: {secretKeyRef: {name: unimo-ray-token, key: token}}}]
            resources: {requests: {cpu: "2", memory: 8Gi}, limits: {cpu: "2", memory: 8Gi}}
            volumeMounts: [{name: data, mountPath: /data}]
        volumes: [{name: data, persistentVolumeClaim: {claimName: unimo-data}}]
  workerGroupSpecs:
    - groupName: cpu
      replicas: 1
      minReplicas: 0
      maxReplicas: 32
      rayStartParams: {num-cpus: "16"}
      template:
        spec:
          containers:
            - name: ray-worker
              image: unimo:latest
              env: [{name: RAY_AUTH_MODE, value: token}, {name: RAY_AUTH_TOKEN, valueFrom: {secretKeyRef: {name: unimo-ray-token, key: token}}}]
              resources: {requests: {cpu: "16", memory: 32Gi}, limits: {cpu: "16", memory: 32Gi}}
              volumeMounts: [{name: data, mountPath: /data}]
          volumes: [{name: data, persistentVolumeClaim: {claimName: unimo-data}}]
    - groupName: gpu-generation
      replicas: 0
      minReplicas: 0
      maxReplicas: 16
      rayStartParams: {num-cpus: "8", num-gpus: "1", resources: '"{\"gpu_generation\": 1}"'}
      template:
        spec:
          containers:
            - name: ray-worker
              image: unimo:latest
              env: [{name: RAY_AUTH_MODE, value: token}, {name: RAY_AUTH_TOKEN, valueFrom: {secretKeyRef: {name: unimo-ray-token, key: token}}}]
              resources:
                requests: {cpu: "8", memory: 96Gi, nvidia.com/gpu: "1"}
                limits: {cpu: "8", memory: 96Gi, nvidia.com/gpu: "1"}
              volumeMounts: [{name: data, mountPath: /data}]
          volumes: [{name: data, persistentVolumeClaim: {claimName: unimo-data}}]
    - groupName: gpu-tracking
      replicas: 0
      minReplicas: 0
      maxReplicas: 16
      rayStartParams: {num-cpus: "8", num-gpus: "1", resources: '"{\"gpu_tracking\": 1}"'}
      template:
        spec:
          containers:
            - name: ray-worker
              image: unimo:latest
              env: [{name: RAY_AUTH_MODE, value: token}, {name: RAY_AUTH_TOKEN, valueFrom: {secretKeyRef: {name: unimo-ray-token, key: token}}}, {name: WARP_CACHE_PATH, value: /data/warp-cache}]
              resources:
                requests: {cpu: "8", memory: 32Gi, nvidia.com/gpu: "1"}
                limits: {cpu: "8", memory: 32Gi, nvidia.com/gpu: "1"}
              volumeMounts: [{name: data, mountPath: /data}]
          volumes: [{name: data, persistentVolumeClaim: {claimName: unimo-data}}]
