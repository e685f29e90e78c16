# The coordinator: exactly one pod, owning one SQLite file on its own
# volume. A StatefulSet rather than a Deployment because it never runs two
# pods at once (a rolling update stops the old pod before starting the new
# one) and because its claim follows the pod across restarts.
#
# Do not raise replicas: there is one database and one writer. Workers and
# clients reach it through the Service clpsweep-coordinator.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: clpsweep-coordinator
  labels:
    app.kubernetes.io/name: clpsweep
    app.kubernetes.io/component: coordinator
spec:
  replicas: 1
  serviceName: clpsweep-coordinator-headless
  selector:
    matchLabels:
      app.kubernetes.io/name: clpsweep
      app.kubernetes.io/component: coordinator
  updateStrategy:
    type: RollingUpdate
  template:
    metadata:
      labels:
        app.kubernetes.io/name: clpsweep
        app.kubernetes.io/component: coordinator
    spec:
      # The programs never talk to the Kubernetes API.
      automountServiceAccountToken: false
      # More than --shutdown-grace below (10 s): on SIGTERM the server stops
      # taking calls, lets running ones finish for 10 s, then closes the
      # database cleanly. Killing it is safe too (SQLite's journal), only
      # less tidy.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # The volume and the token files are made group-owned by 10001.
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: coordinator
          image: clpsweep:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["clpsweep-server"]
          args:
            - --listen
            - 0.0.0.0:7461
            - --db
            - /var/lib/clpsweep/clpsweep.db
            - --client-token-file
            - /run/secrets/clpsweep/client_token
            - --worker-token-file
            - /run/secrets/clpsweep/worker_token
            - --metrics-listen
            - 0.0.0.0:9461
            - --shutdown-grace
            - "10"
          ports:
            - name: grpc
              containerPort: 7461
              protocol: TCP
            - name: metrics
              containerPort: 9461
              protocol: TCP
          # Kubernetes' own gRPC probe (1.24 and later) calls
          # grpc.health.v1.Health/Check, which the server answers without a
          # token. A large database can take a while to open: the startup
          # probe allows five minutes before liveness counts.
          startupProbe:
            grpc:
              port: 7461
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 7461
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 7461
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/clpsweep
            - name: tokens
              mountPath: /run/secrets/clpsweep
              readOnly: true
            # SQLite's temporary files (large sorts) with a read-only root.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tokens
          secret:
            secretName: clpsweep-tokens
            defaultMode: 0440
            items:
              - key: client_token
                path: client_token
              - key: worker_token
                path: worker_token
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
  # The SQLite file and its -wal/-shm companions. Use a block-backed storage
  # class (a cloud disk, local-path, Ceph RBD): SQLite's locking is not safe
  # on NFS or other network file systems.
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: clpsweep
          app.kubernetes.io/component: coordinator
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
