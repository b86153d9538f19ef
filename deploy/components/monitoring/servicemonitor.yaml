# Prometheus Operator: scrape /metrics on the Service's http port. components/tls adds
# HTTPS with the CA to verify against; components/api-keys adds the Bearer key.
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: cobra-ppm
  namespace: cobra-ppm
  labels:
    app.kubernetes.io/name: cobra-ppm
    app.kubernetes.io/part-of: cobra-ppm
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: cobra-ppm
  endpoints:
    - port: http
      path: /metrics
      interval: 15s
      scrapeTimeout: 10s
