# Building a training dataset on a cluster: K pods each label one shard of the same logical run
# (`tpdg sample --shard I/K`), into one shared volume; then one Job merges the shards.
#   kubectl apply -k deploy/k8s/sampling              # the volume and the K-shard Job
#   kubectl wait --for=condition=complete job/tpdg-sample --timeout=24h
#   kubectl apply -f deploy/k8s/sampling/merge-job.yaml
# The run (count, seed, K) is set in sample-job.yaml; a pod that dies is retried and resumes its
# shard from the chunks it finished (sampling is resumable and deterministic per draw).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/name: tpdg
      app.kubernetes.io/component: sample
resources:
  - pvc.yaml
  - sample-job.yaml
images:
  - name: tpdg
    newName: tpdg
    newTag: latest
