# Prefect server + a process worker + a Ray head, all from the codesign CPU image.
#   docker compose -f docker/compose.yaml up --build
# Ports are published on 127.0.0.1 only. UI: http://127.0.0.1:4200
services:
  prefect-server:
    build: { context: .., dockerfile: docker/Dockerfile }
    # 0.0.0.0 inside the compose network (the worker must reach it); published on the host's loopback only
    entrypoint: ["prefect", "server", "start", "--host", "0.0.0.0", "--port", "4200"]
    ports: ["127.0.0.1:4200:4200"]
    volumes: ["prefect-data:/home/codesign/.prefect"]
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:4200/api/health')"]
      interval: 10s
      retries: 12

  ray-head:
    build: { context: .., dockerfile: docker/Dockerfile }
    entrypoint: ["ray", "start", "--head", "--block", "--port", "6379", "--ray-client-server-port", "10001",
                 "--include-dashboard", "false"]
    shm_size: "1gb"
    environment: &ray-auth
      # token authentication on the cluster and its clients; generate one: ray get-auth-token --generate
      RAY_AUTH_MODE: token
      RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:?set RAY_AUTH_TOKEN first, see docker/README.md}
    # Ray tasks write training folders and evaluation chunks into the run folder: same volume, same path
    working_dir: /opt/codesign
    volumes: ["runs:/opt/codesign/runs"]

  worker:
    build: { context: .., dockerfile: docker/Dockerfile }
    depends_on:
      prefect-server: { condition: service_healthy }
      ray-head: { condition: service_started }
    environment:
      <<: *ray-auth
      PREFECT_API_URL: http://prefect-server:4200/api
      RAY_ADDRESS: ray://ray-head:10001
    working_dir: /opt/codesign
    entrypoint: ["sh", "-c", "prefect work-pool create codesign --type process || true; prefect worker start --pool codesign"]
    volumes: ["runs:/opt/codesign/runs"]

volumes:
  prefect-data: {}
  runs: {}
