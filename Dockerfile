# StartLab image: the same code runs the API (`startlab serve`) and workers (`startlab worker`).
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    OMP_NUM_THREADS=1 \
    DATA_DIR=/data \
    STARTLAB_JIT_CACHE=/data/jit-cache

# gcc + libc headers: the solver compiles its interval functions to C (worker/ocp/compiled.py;
# objects cached on the data volume); without them it falls back to CasADi's slower VM.
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY backend backend
COPY worker worker
COPY migrations migrations
COPY frontend frontend
# Editable install keeps migrations/ and frontend/ where the code looks for them (/app).
RUN pip install -e . && useradd --create-home startlab && mkdir -p /data && chown startlab /data
USER startlab
VOLUME ["/data"]
EXPOSE 8000
CMD ["startlab", "serve", "--host", "0.0.0.0", "--port", "8000"]
