# KEDA scales the Deployment on the work in flight: the sum over the pods of
# cobra_inflight_requests (a gauge: requests admitted and not yet answered, queued or
# computing), averaged over a minute to ride out single scrapes. KEDA divides the sum by
# `threshold` to get the replica count it asks for: 4 in flight per pod is two per
# worker (COBRA_WORKERS=2), one computing and one waiting; more than that, and queue
# wait grows faster than a new pod takes to start. CPU stays a second trigger, so load
# that is CPU-heavy but short-lived still scales; the HPA takes the larger of the two.
# If Prometheus does not answer, the in-flight trigger errors and the HPA keeps the
# count it has (it never scales down on a missing metric) while the CPU trigger works.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: cobra-ppm
  namespace: cobra-ppm
  labels:
    app.kubernetes.io/name: cobra-ppm
    app.kubernetes.io/part-of: cobra-ppm
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: cobra-ppm
  minReplicaCount: 2
  maxReplicaCount: 10
  pollingInterval: 15
  advanced:
    horizontalPodAutoscalerConfig:
      # the same pace as base/hpa.yaml: up by 2 pods a minute, down by 1 every 2 minutes
      # after 5 minutes of calm
      behavior:
        scaleUp:
          stabilizationWindowSeconds: 30
          policies:
            - type: Pods
              value: 2
              periodSeconds: 60
        scaleDown:
          stabilizationWindowSeconds: 300
          policies:
            - type: Pods
              value: 1
              periodSeconds: 120
  triggers:
    - type: prometheus
      metricType: AverageValue
      metadata:
        # the Prometheus that scrapes the ServiceMonitor (kube-prometheus-stack's
        # default Service); change it to yours
        serverAddress: http://prometheus-operated.monitoring.svc:9090
        query: sum(avg_over_time(cobra_inflight_requests{namespace="cobra-ppm",service="cobra-ppm"}[1m]))
        threshold: "4"
        # no series at all means the scrape is broken, not that the load is zero
        ignoreNullValues: "false"
    - type: cpu
      metricType: Utilization
      metadata:
        value: "70"
