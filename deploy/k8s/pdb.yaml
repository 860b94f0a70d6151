# Voluntary disruptions (node drains, upgrades) keep at least one pod serving.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: tpdg
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/component: serve
