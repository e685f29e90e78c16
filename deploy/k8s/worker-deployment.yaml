# The workers: as many pods as capacity allows, each running the points of
# its leased jobs on --threads OpenMP threads.
#
# Scale with `kubectl scale deployment/clpsweep-worker --replicas=N`
# (deploy/k8s/README.md). Workers keep no state: a pod lost at any moment
# costs at most the jobs it held, which the coordinator leases again once
# their leases expire.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: clpsweep-worker
  labels:
    app.kubernetes.io/name: clpsweep
    app.kubernetes.io/component: worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: clpsweep
      app.kubernetes.io/component: worker
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 25%
      maxUnavailable: 25%
  template:
    metadata:
      labels:
        app.kubernetes.io/name: clpsweep
        app.kubernetes.io/component: worker
    spec:
      automountServiceAccountToken: false
      # On SIGTERM (scale-down, rollout, drain, preemption) the worker leases
      # nothing more, finishes and uploads the jobs in hand within --grace
      # (30 s), and hands back unrun those it could not finish. The remaining 60 s cover the
      # uploads and hand-backs (each call has a 30 s deadline). Keep this
      # above --grace plus 30.
      terminationGracePeriodSeconds: 90
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: worker
          image: clpsweep:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["clpsweep-worker"]
          args:
            - --coordinator
            - clpsweep-coordinator:7461
            - --token-file
            - /run/secrets/clpsweep/worker_token
            # Equal to the CPU request and limit below: fewer threads leave
            # paid-for cores idle, more make OpenMP threads fight over the
            # CFS quota and run slower than they would one per core.
            - --threads
            - "4"
            - --grace
            - "30"
            - --health-listen
            - 0.0.0.0:7462
          ports:
            - name: health
              containerPort: 7462
              protocol: TCP
          # SERVING while the worker reaches the coordinator, NOT_SERVING
          # otherwise. Readiness only: restarting a worker does not bring an
          # unreachable coordinator back, so there is no liveness probe.
          readinessProbe:
            grpc:
              port: 7462
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          # Requests equal to limits (Guaranteed QoS): with the kubelet's
          # static CPU manager policy each worker then gets whole cores.
          # Change cpu and --threads together. Memory: a default 16R point
          # peaks near 200 MB per thread; 4 threads and their batch of
          # results fit in 2 GiB.
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              cpu: "4"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tokens
              mountPath: /run/secrets/clpsweep
              readOnly: true
      volumes:
        # The worker token only: a worker never holds the client token.
        - name: tokens
          secret:
            secretName: clpsweep-tokens
            defaultMode: 0440
            items:
              - key: worker_token
                path: worker_token
