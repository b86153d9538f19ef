# Prometheus configuration for docker/compose.yaml: scrape the service's /metrics.
global:
  scrape_interval: 5s
  evaluation_interval: 15s

scrape_configs:
  - job_name: cobra-ppm
    metrics_path: /metrics
    # With COBRA_API_KEYS set, /metrics asks for a key like every other route; the
    # server reads `Authorization: Bearer KEY`, which is what this sends. compose.yaml
    # writes COBRA_METRICS_KEY (one of the server's keys) into this file; a server
    # without keys ignores the header.
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/cobra-ppm-metrics-key
    static_configs:
      - targets: ["cobra-ppm:8000"]
