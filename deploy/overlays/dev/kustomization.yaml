# A single small replica for a laptop cluster (kind, minikube) with a locally built
# image: `scripts/build_image.sh cobra-ppm:dev && kubectl apply -k deploy/overlays/dev`
# (without a cluster: `podman play kube` of `kubectl kustomize deploy/overlays/dev`, docs/deploy.md)
# Plain Kubernetes only: no Prometheus Operator, no KEDA (the base's CPU HPA, 1 to 2 pods).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
images:
  - name: cobra-ppm
    newTag: dev
configMapGenerator:
  - name: cobra-ppm-config
    behavior: merge
    literals:
      - COBRA_WORKERS=1
patches:
  - target:
      kind: Deployment
      name: cobra-ppm
    patch: |-
      - op: replace
        path: /spec/template/spec/containers/0/resources
        value:
          requests: {cpu: 500m, memory: 768Mi}
          limits: {cpu: "1", memory: 1Gi}
  - target:
      kind: HorizontalPodAutoscaler
      name: cobra-ppm
    patch: |-
      - op: replace
        path: /spec/minReplicas
        value: 1
      - op: replace
        path: /spec/maxReplicas
        value: 2
  - target:
      kind: PodDisruptionBudget
      name: cobra-ppm
    patch: |-
      - op: replace
        path: /spec/minAvailable
        value: 0
