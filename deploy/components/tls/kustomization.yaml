# TLS on both ports (REST 8000 and gRPC 50051) from the Secret `cobra-ppm-tls`, which you
# create: cert-manager writes tls.crt, tls.key and ca.crt; by hand,
#   kubectl -n cobra-ppm create secret generic cobra-ppm-tls \
#     --from-file=tls.crt --from-file=tls.key --from-file=ca.crt
# (for a self-signed certificate, ca.crt is tls.crt). The certificate must name
# cobra-ppm.cobra-ppm.svc: Prometheus verifies it under that name (serverName below).
# The server reads the files at start: a renewed certificate takes a rollout.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
configMapGenerator:
  - name: cobra-ppm-config
    behavior: merge
    literals:
      - COBRA_TLS_CERT=/etc/cobra-ppm/tls/tls.crt
      - COBRA_TLS_KEY=/etc/cobra-ppm/tls/tls.key
patches:
  # the kubelet's probes over HTTPS (it does not verify the certificate); same paths,
  # same port, and /healthz and /readyz stay open with API keys on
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
                startupProbe:
                  httpGet:
                    scheme: HTTPS
                livenessProbe:
                  httpGet:
                    scheme: HTTPS
                readinessProbe:
                  httpGet:
                    scheme: HTTPS
                volumeMounts:
                  - name: tls
                    mountPath: /etc/cobra-ppm/tls
                    readOnly: true
            volumes:
              - name: tls
                secret:
                  secretName: cobra-ppm-tls
                  # readable by the pod's fsGroup (10001), the server's group
                  defaultMode: 0440
  # Prometheus scrapes the pods over HTTPS and checks the certificate against ca.crt
  # (a no-op where components/monitoring is not used)
  - target:
      group: monitoring.coreos.com
      kind: ServiceMonitor
      name: cobra-ppm
    patch: |-
      - op: add
        path: /spec/endpoints/0/scheme
        value: https
      - op: add
        path: /spec/endpoints/0/tlsConfig
        value:
          serverName: cobra-ppm.cobra-ppm.svc
          ca:
            secret:
              name: cobra-ppm-tls
              key: ca.crt
