# Scale on CPU: a solve keeps a worker's core busy, so CPU utilisation tracks load.
# hpa-queue-depth.yaml (not applied by default) scales on tpdg_queue_depth instead, the
# earlier signal, for clusters with a custom-metrics adapter.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tpdg
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: tpdg
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
