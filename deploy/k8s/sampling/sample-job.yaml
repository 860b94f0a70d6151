# One logical run of `tpdg sample`, split in K = 16 shards (chunks dealt round-robin), one pod
# per shard index. Every pod gets the same --n and --seed: the shard index alone decides its
# draws, so the merged dataset equals a single-machine run of the same command.
apiVersion: batch/v1
kind: Job
metadata:
  name: tpdg-sample
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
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
        - name: sample
          image: tpdg
          imagePullPolicy: IfNotPresent
          command: ["sh", "-c"]
          # JOB_COMPLETION_INDEX is set by Kubernetes for Indexed Jobs.
          args:
            - >-
              exec tpdg sample --n 64000 --seed 1 --threads 2
              --shard "${JOB_COMPLETION_INDEX}/16"
              --out "/data/train-64k/shard-${JOB_COMPLETION_INDEX}"
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 2Gi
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
