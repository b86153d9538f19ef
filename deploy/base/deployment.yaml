# Stateless replicas: every pod answers any query on its own (no shared state, no
# session affinity), so scaling out is adding replicas behind the Service.
# No `replicas:` here: the autoscaler owns the count (hpa.yaml, or KEDA's in
# components/keda-inflight). With the field set, every `kubectl apply` would reset the
# count the autoscaler chose; without it, a new Deployment starts at 1 and the
# autoscaler raises it to its minimum.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: cobra-ppm
spec:
  revisionHistoryLimit: 5
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  selector:
    matchLabels:
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/component: server
    spec:
      # SIGTERM -> the server stops being ready and drains in-flight queries for up to
      # COBRA_DRAIN_TIMEOUT_S = 30 s; with the 5 s preStop pause and 10 s of slack,
      # 45 s passes before the kubelet sends SIGKILL.
      terminationGracePeriodSeconds: 45
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/component: server
      containers:
        - name: cobra-ppm
          image: cobra-ppm
          imagePullPolicy: IfNotPresent
          args: ["--host", "0.0.0.0"]
          envFrom:
            - configMapRef:
                name: cobra-ppm-config
          ports:
            - name: http
              containerPort: 8000
              protocol: TCP
            - name: grpc
              containerPort: 50051
              protocol: TCP
          # Sizing basis (measured on the 2-vCPU dev machine, PyBullet 3.2.7, torch 2.13
          # CPU): RSS of the whole process tree with COBRA_WORKERS=2 is ~845 MiB idle and
          # ~855 MiB after a load run of default-size queries (server ~270 MiB, ~290 MiB
          # per worker, resource tracker ~13 MiB). Limit 1.5 GiB leaves ~75 % headroom;
          # add ~300 MiB per extra worker. CPU: one core per worker (each worker is
          # single-threaded PyBullet + torch with set_num_threads(1)).
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 1536Mi
          # Probes speak plain HTTP here; components/tls switches them to HTTPS (the kubelet
          # does not verify the certificate). /healthz and /readyz need no API key.
          startupProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 2
            failureThreshold: 45
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          lifecycle:
            preStop:
              # let the endpoints controller take the pod out of the Service before the
              # drain starts, so no new query lands on a draining pod
              exec:
                command: ["sleep", "5"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
            - name: shm
              mountPath: /dev/shm
      volumes:
        # writable scratch (the root filesystem is read-only) and the shared memory the
        # worker pool's multiprocessing primitives use
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
        - name: shm
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
