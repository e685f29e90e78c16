# The coordinator's addresses.
#
# clpsweep-coordinator (ClusterIP): what workers and clients dial
# (clpsweep-coordinator:7461 in the namespace) and what Prometheus scrapes
# through the prometheus.io/* annotations (metrics on 9461, no token).
apiVersion: v1
kind: Service
metadata:
  name: clpsweep-coordinator
  labels:
    app.kubernetes.io/name: clpsweep
    app.kubernetes.io/component: coordinator
  annotations:
    prometheus.io/scrape: "true"
    prometheus.io/port: "9461"
    prometheus.io/path: /metrics
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: clpsweep
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 7461
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
    - name: metrics
      port: 9461
      targetPort: metrics
      protocol: TCP
      appProtocol: http
---
# The StatefulSet's governing Service (headless): it gives the one
# coordinator pod its stable DNS name,
# clpsweep-coordinator-0.clpsweep-coordinator-headless.
apiVersion: v1
kind: Service
metadata:
  name: clpsweep-coordinator-headless
  labels:
    app.kubernetes.io/name: clpsweep
    app.kubernetes.io/component: coordinator
spec:
  clusterIP: None
  # Resolvable before the pod is ready, so a restarting coordinator keeps
  # its name.
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: clpsweep
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 7461
      targetPort: grpc
      protocol: TCP
