# syntax=docker/dockerfile:1
# The agentd image: the `agentd` console script with the bundled maps and robot configs.
# Build from the repository root (the build context must be the repo, not docker/):
#   docker build -f docker/Dockerfile -t agentd .
#   docker run --rm agentd run doorway --robots 4 --trials 5 --json
# See docker/README.md.

# ---- build: a wheel from the sources (a non-editable install carries maps/ and configs/ as
# ---- agentd.data.maps / agentd.data.configs, see pyproject.toml)
FROM python:3.11-slim AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_ROOT_USER_ACTION=ignore
WORKDIR /src
# only what the wheel is built from (README* may not exist yet; the glob may match nothing)
COPY pyproject.toml README* ./
COPY agentd/ agentd/
COPY drivers/ drivers/
COPY maps/ maps/
COPY configs/ configs/
RUN python -m pip wheel --no-deps --wheel-dir /dist .

# ---- runtime: the wheel and its dependencies from PyPI, no sources
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_ROOT_USER_ACTION=ignore \
    MPLBACKEND=Agg \
    MPLCONFIGDIR=/tmp/matplotlib
COPY --from=build /dist/ /tmp/dist/
RUN python -m pip install /tmp/dist/*.whl \
    && rm -rf /tmp/dist \
    && agentd --version \
    && agentd maps > /dev/null
# an unprivileged user; /out is where plots go (bind-mount a host folder there)
RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin agentd \
    && mkdir -p /out \
    && chown agentd:agentd /out
USER agentd
WORKDIR /home/agentd
ENTRYPOINT ["agentd"]
CMD ["--help"]
