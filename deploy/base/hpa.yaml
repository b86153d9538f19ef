# Queries are CPU-bound (physics rollouts), so CPU utilisation tracks load well.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: cobra-ppm
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: cobra-ppm
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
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
