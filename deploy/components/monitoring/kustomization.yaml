# The Prometheus Operator's ServiceMonitor for the service (a CRD: add this component only
# where the operator is installed; the dev overlay goes without it).
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
resources:
  - servicemonitor.yaml
