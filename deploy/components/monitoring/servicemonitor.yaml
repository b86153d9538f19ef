# Prometheus Operator: scrape /metrics on the Service's http port.
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: cobra-ppm
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: cobra-ppm
  endpoints:
    - port: http
      path: /metrics
      interval: 15s
      scrapeTimeout: 10s
