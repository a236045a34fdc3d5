# The image the Kubernetes Jobs (k8s_convert.yaml) and dask-kubernetes workers run:
# pointao built without the viewer, plus Dask for dask_convert.py's workers.
#   docker build -f tools/cluster/Dockerfile -t pointao:latest .
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --no-default-features --features remote --bin pointao

FROM python:3.11-slim-bookworm
RUN pip install --no-cache-dir 'dask[distributed]'
COPY --from=build /src/target/release/pointao /usr/local/bin/pointao
COPY tools/cluster/dask_convert.py /usr/local/bin/dask_convert.py
