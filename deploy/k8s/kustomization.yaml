# tpdg serving: `kubectl apply -k deploy/k8s`. The sampling Jobs are a separate kustomization
# (deploy/k8s/sampling), applied when a dataset is built.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/name: tpdg
    includeSelectors: true
resources:
  - deployment.yaml
  - service.yaml
  - hpa.yaml
  - pdb.yaml
configMapGenerator:
  # The service's configuration file: the shipped defaults (config/default.toml, compiled into
  # the binary) layered under these overrides, then TPDG__ environment variables.
  - name: tpdg-config
    files:
      - tpdg.toml
images:
  - name: tpdg
    newName: tpdg
    newTag: latest
