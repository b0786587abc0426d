# Two commands do everything on a fresh machine (both bootstrap as needed):
#   make run    the main job: the node graph on the default scenario, recorded, with a summary
#   make test   lint + the test suite
SHELL := /bin/bash
ENV := source scripts/env.sh
RUN_DIR ?= runs/main

.PHONY: bootstrap run test lint bench

bootstrap:
	@bash scripts/bootstrap.sh

run: bootstrap
	@$(ENV) && bash scripts/main_job.sh "$(RUN_DIR)"

lint: bootstrap
	@$(ENV) && ruff check .

test: bootstrap
	@$(ENV) && ruff check . && python -m pytest
