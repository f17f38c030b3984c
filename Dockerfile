# Contour Teach web app: the same install as the README (pip install -e . into a venv, as `make setup`
# does), served on 0.0.0.0:8000 with the data dir on a volume. viser stays on the container's loopback;
# the app proxies it at /viser on port 8000.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# make: the README's entry point; libgl/egl/osmesa are not needed (no offscreen rendering server-side).
RUN apt-get update \
    && apt-get install -y --no-install-recommends make \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md Makefile ./
COPY sim ./sim
COPY app ./app
COPY static ./static
# `make setup` = python3 -m venv .venv && .venv/bin/pip install -e '.[test]' (what CI tests).
RUN make setup && useradd --create-home --uid 1000 teach && mkdir -p /data && chown teach /data

ENV CONTOUR_TEACH_HOST=0.0.0.0 \
    CONTOUR_TEACH_PORT=8000 \
    CONTOUR_TEACH_DATA_DIR=/data
# Bound to 0.0.0.0, the app requires accounts and refuses to start without one. The first admin:
#   docker run -e CONTOUR_TEACH_ADMIN_USER=admin -e CONTOUR_TEACH_ADMIN_PASSWORD='a long secret' ...
# (read once, while no account exists), or before the first start:
#   docker run --rm -i -v ct-data:/data contour-teach /app/.venv/bin/contour-teach user add admin --role admin --data-dir /data
# Name the host you reach it by in CONTOUR_TEACH_ALLOWED_HOSTS (IP addresses pass as they are).
VOLUME ["/data"]
EXPOSE 8000
USER teach
HEALTHCHECK --interval=30s --timeout=3s CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/health').status != 200)"
CMD ["/app/.venv/bin/contour-teach", "serve"]
