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
ENTRYPOINT ["auv-mission"]
