# Variant of hpa.yaml on the service's own queue: tpdg_queue_depth (jobs waiting for a solver
# worker, exported at /metrics) averaged over the pods. Needs a custom-metrics adapter (e.g.
# prometheus-adapter) that serves the pod metric `tpdg_queue_depth`. Apply it instead of
# hpa.yaml: `kubectl apply -f deploy/k8s/hpa-queue-depth.yaml`.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tpdg
  labels:
    app.kubernetes.io/name: tpdg
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: tpdg
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Pods
      pods:
        metric:
          name: tpdg_queue_depth
        target:
          type: AverageValue
          averageValue: "1"
