# The guidance service. Replicas are interchangeable (the service is stateless): the Service
# balances over the ready ones, /readyz turns 503 while a pod drains.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tpdg
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/component: serve
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/component: serve
      annotations:
        # Prometheus' kubernetes_sd pod scraping convention (no operator CRD needed).
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM starts the drain: stop accepting, finish in-flight solves (each bounded by
      # server.deadline_ms = 1 s), exit 0. preStop first gives the endpoints controller time to
      # take the pod out of the Service, so no new request arrives after the listener closes.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: tpdg
          image: tpdg
          imagePullPolicy: IfNotPresent
          # `command` replaces the image's ENTRYPOINT (`tpdg serve`), `args` its CMD.
          command: ["tpdg"]
          args: ["serve", "--config", "/etc/tpdg/tpdg.toml"]
          ports:
            - name: http
              containerPort: 8080
            - name: grpc
              containerPort: 50051
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 2
            failureThreshold: 1
          livenessProbe:
            httpGet:
              path: /livez
              port: http
            initialDelaySeconds: 5
            periodSeconds: 10
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "5"]
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/tpdg
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: tpdg-config
