# The auv-mission image: every service and tool runs from it as `auv-mission COMMAND`.
FROM python:3.11-slim
WORKDIR /app
COPY requirements.lock ./
RUN pip install --no-cache-dir -r requirements.lock
COPY pyproject.toml README.md LICENSE ./
COPY common common
COPY services services
COPY auv_mission auv_mission
COPY scenarios scenarios
RUN pip install --no-cache-dir --no-deps .
# One thread per numeric library: each service scales by processes (replicas), as the supervisor's
# children do (auv_mission/supervisor.py: THREAD_DEFAULTS).
ENV OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
ENTRYPOINT ["auv-mission"]
