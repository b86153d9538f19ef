# COBRA-PPM on Kubernetes: `kubectl apply -k deploy/base` (or an overlay). The base needs
# nothing but Kubernetes itself: the Prometheus Operator's ServiceMonitor, TLS, API keys
# and KEDA autoscaling are components (../components) that overlays add.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: cobra-ppm
labels:
  - pairs:
      app.kubernetes.io/name: cobra-ppm
      app.kubernetes.io/part-of: cobra-ppm
    includeSelectors: true
resources:
  - namespace.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
configMapGenerator:
  # The server's COBRA_ settings (see the README's config table). A change rolls the pods.
  - name: cobra-ppm-config
    literals:
      - COBRA_HOST=0.0.0.0
      - COBRA_HTTP_PORT=8000
      - COBRA_GRPC_PORT=50051
      # one worker per CPU of the container's limit (deployment.yaml)
      - COBRA_WORKERS=2
      - COBRA_MAX_INFLIGHT=64
      - COBRA_DRAIN_TIMEOUT_S=30
      - COBRA_LOG_LEVEL=info
images:
  # the image built by `docker build -f docker/Dockerfile -t cobra-ppm:0.1.0 .`; point it
  # at your registry with `kustomize edit set image cobra-ppm=REGISTRY/cobra-ppm:TAG`
  - name: cobra-ppm
    newTag: 0.1.0
