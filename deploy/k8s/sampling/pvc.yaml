# The shared dataset volume: every shard writes its own directory, the merge reads them all.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tpdg-data
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 10Gi
