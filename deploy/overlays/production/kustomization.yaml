# A production cluster with the Prometheus Operator and KEDA: TLS on both ports, API keys,
# the ServiceMonitor (scraping over HTTPS with a key), and scaling on in-flight requests.
# Create the Secrets cobra-ppm-tls and cobra-ppm-api-keys first (see the components).
#   kubectl apply -k deploy/overlays/production
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
components:
  - ../../components/monitoring
  - ../../components/tls
  - ../../components/api-keys
  - ../../components/keda-inflight
