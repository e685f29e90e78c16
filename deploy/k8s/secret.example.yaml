# The two bearer tokens, as files the programs read (--*-token-file).
#
# This file is a template and not part of kustomization.yaml: applying it as
# it stands would put a known token in front of the coordinator. Its
# placeholders hold spaces, which clpsweep refuses as a token, so a copy
# applied by mistake stops the coordinator from starting rather than
# running it with a guessable token. Create the real Secret once, in the
# namespace you deploy to:
#
#   openssl rand -hex 32 > client.token
#   openssl rand -hex 32 > worker.token
#   kubectl create secret generic clpsweep-tokens \
#       --from-file=client_token=client.token \
#       --from-file=worker_token=worker.token
#
# Rotating: replace the Secret (kubectl create ... --dry-run=client -o yaml |
# kubectl replace -f -), then restart the coordinator and the workers; each
# program reads its token once, at start.
apiVersion: v1
kind: Secret
metadata:
  name: clpsweep-tokens
  labels:
    app.kubernetes.io/name: clpsweep
type: Opaque
stringData:
  # Held by users of the clpsweep client: submit, cancel, read results.
  client_token: "REPLACE WITH THE OUTPUT OF openssl rand -hex 32"
  # Held by workers only: lease jobs, report results.
  worker_token: "REPLACE WITH THE OUTPUT OF openssl rand -hex 32"
