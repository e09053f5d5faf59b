# The service on one host: PostgreSQL, a Ray head, CPU and GPU workers, and the control plane (API,
# dashboard, dispatcher). Every container shares /data (artifacts, dataset, warp kernel cache).
#   export UNIMO_RAY_TOKEN=$(openssl rand -hex 32)   # Ray's ports take only callers with this token
#   docker compose -f infra/docker-compose.yml up --build
#   open http://localhost:8000/ ; unimo submit --server http://localhost:8000 --propose 100
# Only the API is published, on this host's loopback; the Ray ports stay on the compose network.
x-unimo: &unimo
  build: {context: .., dockerfile: infra/docker/Dockerfile}
  image: unimo:latest
  volumes: [unimo-data:/data]
  environment: &env
    UNIMO_DATABASE_URL: postgresql+psycopg://unimo:unimo@postgres:5432/unimo
    UNIMO_ARTIFACTS_URL: /data/artifacts
    UNIMO_DATASET_DIR: /data/dataset
    UNIMO_RAY_ADDRESS: ray-head:6379
    RAY_AUTH_MODE: token
    RAY_AUTH_TOKEN: ${UNIMO_RAY_TOKEN:?set UNIMO_RAY_TOKEN to a random secret}
    # GPU stages go to the workers that advertise their custom resources.
    UNIMO_STAGE_RESOURCES: >-
      {"generating": {"num_cpus": 1, "resources": {"gpu_generation": 1}},
       "tracking": {"num_cpus": 1, "num_gpus": 1, "resources": {"gpu_tracking": 1}, "max_concurrency": 8}}

services:
  postgres:
    image: postgres:16
    environment: {POSTGRES_USER: unimo, POSTGRES_PASSWORD: unimo, POSTGRES_DB: unimo}
    volumes: [pg-data:/var/lib/postgresql/data]
    healthcheck: {test: ["CMD", "pg_isready", "-U", "unimo"], interval: 2s, retries: 30}

  ray-head:
    <<: *unimo
    command: ray start --head --port=6379 --num-cpus=0 --block

  ray-cpu:
    <<: *unimo
    command: ray start --address=ray-head:6379 --num-cpus=8 --block
    depends_on: [ray-head]
    deploy: {replicas: 1}

  ray-gpu:
    <<: *unimo
    command: >-
      ray start --address=ray-head:6379 --num-cpus=8 --num-gpus=1
      --resources='{"gpu_generation": 1, "gpu_tracking": 1}' --block
    depends_on: [ray-head]
    deploy:
      resources:
        reservations:
          devices: [{driver: nvidia, count: 1, capabilities: [gpu]}]

  api:
    <<: *unimo
    command: sh -c "unimo serve --host 0.0.0.0 --port 8000"
    ports: ["127.0.0.1:8000:8000"]
    depends_on:
      postgres: {condition: service_healthy}
      ray-head: {condition: service_started}

volumes:
  unimo-data:
  pg-data:
