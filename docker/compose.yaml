# COBRA-PPM with its monitoring: the service, Prometheus scraping /metrics, and
# Grafana with the provisioned "COBRA-PPM" dashboard.
#
#   docker compose -f docker/compose.yaml up --build
#
# REST http://localhost:8000 (docs at /docs), gRPC localhost:50051,
# Prometheus http://localhost:9090, Grafana http://localhost:3000 (anonymous viewer;
# admin password from GRAFANA_ADMIN_PASSWORD).
#
# API keys on, with Prometheus still scraping (it sends COBRA_METRICS_KEY, which must be
# one of COBRA_API_KEYS; needs Docker Compose 2.23.1 or newer for `configs.content`):
#   COBRA_API_KEYS=robot-key,scrape-key COBRA_METRICS_KEY=scrape-key \
#     docker compose -f docker/compose.yaml up --build
name: cobra-ppm

services:
  cobra-ppm:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: cobra-ppm:0.1.0
    environment:
      COBRA_WORKERS: "2"
      COBRA_MAX_INFLIGHT: "64"
      COBRA_DRAIN_TIMEOUT_S: "30"
      COBRA_LOG_LEVEL: info
      # empty: no authentication; "key-one,key-two" turns it on
      COBRA_API_KEYS: ${COBRA_API_KEYS:-}
    ports:
      - "8000:8000"
      - "50051:50051"
    # longer than the server's 30 s drain, so in-flight queries finish on `docker compose stop`
    stop_grace_period: 45s
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 1536M
    restart: unless-stopped

  prometheus:
    image: prom/prometheus:v2.53.0
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.retention.time=7d
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
    configs:
      # the key prometheus.yml's `authorization` sends (credentials_file)
      - source: cobra-ppm-metrics-key
        target: /etc/prometheus/cobra-ppm-metrics-key
    ports:
      - "9090:9090"
    depends_on:
      - cobra-ppm
    restart: unless-stopped

  grafana:
    image: grafana/grafana:11.1.0
    environment:
      GF_AUTH_ANONYMOUS_ENABLED: "true"
      GF_AUTH_ANONYMOUS_ORG_ROLE: Viewer
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:-change-me}
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/cobra-ppm.json
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "3000:3000"
    depends_on:
      - prometheus
    restart: unless-stopped

configs:
  cobra-ppm-metrics-key:
    # not empty when unset: a server without keys ignores whatever key it is sent
    content: ${COBRA_METRICS_KEY:-unset}
