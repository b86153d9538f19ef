# Autoscaling on in-flight requests with KEDA (needs KEDA and a Prometheus that scrapes
# the pods, e.g. components/monitoring). KEDA creates and owns the HPA, and refuses a
# ScaledObject whose Deployment already has one, so base/hpa.yaml is taken out.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - scaledobject.yaml
patches:
  - patch: |-
      $patch: delete
      apiVersion: autoscaling/v2
      kind: HorizontalPodAutoscaler
      metadata:
        name: cobra-ppm
