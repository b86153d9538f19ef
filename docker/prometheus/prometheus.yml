# Prometheus configuration for docker/compose.yaml: scrape the service's /metrics.
global:
  scrape_interval: 5s
  evaluation_interval: 15s

scrape_configs:
  - job_name: cobra-ppm
    metrics_path: /metrics
    static_configs:
      - targets: ["cobra-ppm:8000"]
