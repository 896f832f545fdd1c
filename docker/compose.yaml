# Prefect server + a process worker + a Ray head, all from the codesign CPU image.
#   docker compose -f docker/compose.yaml up --build
# Ports are published on 127.0.0.1 only. UI: http://127.0.0.1:4200
services:
  prefect-server:
    build: { context: .., dockerfile: docker/Dockerfile }
    entrypoint: ["prefect", "server", "start", "--host", "0.0.0.0", "--port", "4200"]
    ports: ["127.0.0.1:4200:4200"]
    volumes: ["prefect-data:/home/codesign/.prefect"]

  ray-head:
    build: { context: .., dockerfile: docker/Dockerfile }
    entrypoint: ["ray", "start", "--head", "--block", "--port", "6379", "--include-dashboard", "false"]
    shm_size: "1gb"

  worker:
    build: { context: .., dockerfile: docker/Dockerfile }
    depends_on: [prefect-server, ray-head]
    environment:
      PREFECT_API_URL: http://prefect-server:4200/api
    working_dir: /opt/codesign
    entrypoint: ["sh", "-c", "prefect work-pool create codesign --type process || true; prefect worker start --pool codesign"]
    volumes: ["runs:/home/codesign/runs"]

volumes:
  prefect-data: {}
  runs: {}
