# The guidance service and the closed-loop simulator side by side:
#   docker compose up --build
# The simulator waits for the service's health check, flies the nominal descent re-planning
# every 5 s over the compose network, prints its touchdown report and exits.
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
