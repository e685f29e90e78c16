# clpsweep on Kubernetes: one coordinator (StatefulSet with its SQLite
# volume), its Services and a Deployment of workers. No namespace is set:
#
#   kubectl create namespace clpsweep
#   kubectl -n clpsweep create secret generic clpsweep-tokens \
#       --from-file=client_token=client.token --from-file=worker_token=worker.token
#   kubectl -n clpsweep apply -k deploy/k8s
#
# The Secret is not listed here on purpose (secret.example.yaml says why);
# create it first. To pin a namespace or an image from your registry, use an
# overlay:
#
#   resources: [../../deploy/k8s]
#   namespace: research
#   images:
#     - name: clpsweep
#       newName: registry.example.org/clpsweep
#       newTag: 0.1.0
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - coordinator-service.yaml
  - coordinator-statefulset.yaml
  - worker-deployment.yaml
labels:
  - pairs:
      app.kubernetes.io/part-of: clpsweep
images:
  - name: clpsweep
    newTag: 0.1.0
