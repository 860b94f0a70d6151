# After tpdg-sample completed: joins the 16 shards into /data/train-64k/merged (refusing shards
# of another run). `kubectl apply -f deploy/k8s/sampling/merge-job.yaml`. `tpdg dataset relabel`
# does not shard; run it on the merged dataset the same way (one pod, all its cores) when a
# search change calls for it (datasets/README.md).
apiVersion: batch/v1
kind: Job
metadata:
  name: tpdg-merge
  labels:
    app.kubernetes.io/name: tpdg
    app.kubernetes.io/component: merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: merge
          image: tpdg:latest
          imagePullPolicy: IfNotPresent
          command: ["sh", "-c"]
          args:
            - exec tpdg dataset merge --out /data/train-64k/merged /data/train-64k/shard-*
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: tpdg-data
