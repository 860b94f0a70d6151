# The guidance service and the closed-loop simulator side by side:
#   docker compose up --build
# The simulator waits for the service's health check, flies the nominal descent re-planning
# every 5 s over the compose network, prints its touchdown report and exits.
#
# A production setting (`docker compose --profile production up tpdg-prod`): bearer tokens and
# TLS on HTTP and gRPC from compose secrets (create deploy/secrets/tokens, one token of at least
# 16 characters per line, and deploy/secrets/tls.crt + tls.key, e.g. from your CA), /metrics
# only on the admin port 9090, which is not published: the scraper reaches it on the compose
# network.
services:
  tpdg:
    build: .
    image: tpdg:latest
    ports:
      - "8080:8080"
      - "50051:50051"
  sim:
    image: tpdg:latest
    depends_on:
      tpdg:
        condition: service_healthy
    entrypoint: ["tpdg", "sim", "--url", "http://tpdg:8080", "--replan-every", "5"]
    restart: "no"
  tpdg-prod:
    profiles: ["production"]
    image: tpdg:latest
    environment:
      TPDG__SERVER__AUTH_TOKENS_FILE: /run/secrets/tpdg_tokens
      TPDG__SERVER__TLS_CERT_FILE: /run/secrets/tpdg_tls_cert
      TPDG__SERVER__TLS_KEY_FILE: /run/secrets/tpdg_tls_key
      TPDG__SERVER__ADMIN_LISTEN: 0.0.0.0:9090
      TPDG__SERVER__LOG_FORMAT: json
    secrets: [tpdg_tokens, tpdg_tls_cert, tpdg_tls_key]
    ports:
      - "8443:8080"
      - "50443:50051"
    healthcheck:
      # /livez needs no token; -k: the probe checks liveness, not the certificate.
      test: ["CMD", "curl", "-fsSk", "https://127.0.0.1:8080/livez"]
      interval: 10s
      timeout: 2s
      retries: 3
secrets:
  tpdg_tokens:
    file: ./deploy/secrets/tokens
  tpdg_tls_cert:
    file: ./deploy/secrets/tls.crt
  tpdg_tls_key:
    file: ./deploy/secrets/tls.key
