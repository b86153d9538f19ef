# API keys on (COBRA_API_KEYS) from the Secret `cobra-ppm-api-keys`, which you create:
#   kubectl -n cobra-ppm create secret generic cobra-ppm-api-keys \
#     --from-literal=api-keys=ROBOT_KEY,SCRAPE_KEY --from-literal=metrics-key=SCRAPE_KEY
# api-keys is the server's comma-separated list; metrics-key is the one of them that
# Prometheus sends. /metrics asks for a key like every other route (only /healthz and
# /readyz are open), and the server reads it from `Authorization: Bearer KEY`, which is
# what a ServiceMonitor's `authorization` (type Bearer) sends. Rotating: add the new key
# to api-keys, roll, switch metrics-key and the clients, then drop the old key.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  - target:
      kind: Deployment
      name: cobra-ppm
    patch: |-
      apiVersion: apps/v1
      kind: Deployment
      metadata:
        name: cobra-ppm
      spec:
        template:
          spec:
            containers:
              - name: cobra-ppm
                env:
                  - name: COBRA_API_KEYS
                    valueFrom:
                      secretKeyRef:
                        name: cobra-ppm-api-keys
                        key: api-keys
  # a no-op where components/monitoring is not used
  - target:
      group: monitoring.coreos.com
      kind: ServiceMonitor
      name: cobra-ppm
    patch: |-
      - op: add
        path: /spec/endpoints/0/authorization
        value:
          type: Bearer
          credentials:
            name: cobra-ppm-api-keys
            key: metrics-key
