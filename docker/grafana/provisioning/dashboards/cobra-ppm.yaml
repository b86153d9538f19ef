apiVersion: 1
providers:
  - name: cobra-ppm
    folder: COBRA-PPM
    type: file
    disableDeletion: true
    updateIntervalSeconds: 30
    options:
      path: /var/lib/grafana/dashboards
