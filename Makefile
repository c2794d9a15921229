# Set-up and the main jobs. Every target installs what it needs into .venv first.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.hearshape-installed

.PHONY: install demo test bench bench-coma clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@# open3d (point clouds, scans) loads Debian's libusb-1.0: installed here when missing and we are root
	@if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian's libusb-1.0-0 (open3d needs it)"; \
	    apt-get install -y -qq libusb-1.0-0 >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq libusb-1.0-0; }; \
	  else echo "open3d needs libusb-1.0: run 'sudo apt-get install -y libusb-1.0-0', then make again"; exit 1; fi; fi
	@echo "installing hearshape and its dependencies into $(VENV) (about a minute on a fresh machine)"
	# torch==2.13.0 stands in the same command as everything that depends on it: the CPU build
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt torch==2.13.0 -e ".[dev,cvxopt]"
	@touch $@

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/hearshape demo --out runs/demo --overwrite true

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/spectra.py
	$(BIN)/python benchmarks/eigensolver.py
	$(BIN)/python benchmarks/learning.py
	$(BIN)/python benchmarks/tasks.py
	$(BIN)/python benchmarks/explorer.py --model runs/demo/model.ckpt benchmarks/results/coma_like/paper.ckpt  # the face after make bench-coma
	$(BIN)/python benchmarks/cli.py
	$(BIN)/python benchmarks/alignment.py
	$(BIN)/python benchmarks/scans.py
	$(BIN)/python benchmarks/remeshers.py  # every remesher on the real meshes of ../shared/data (--data PATH)
	$(BIN)/python benchmarks/confidence.py  # after make demo: it reads runs/demo/model.ckpt
	$(BIN)/python benchmarks/confidence.py --points-model runs/demo/pointcloud.ckpt  # the point clouds' confidence, the demo's point model
	$(BIN)/python benchmarks/scan_fits.py  # after make demo: the shape fit of scans, the table docs/data.md quotes (printed)
	$(BIN)/python benchmarks/cycle.py
	$(BIN)/python benchmarks/matching.py  # add --pyfm-landmarks PATH for the lion-to-cat row
	$(BIN)/python benchmarks/segmentation.py  # after make demo: the demo's two models
	$(BIN)/python benchmarks/contours.py  # 2D contours: about 10 minutes of spectra and 3 x 3000 steps
	$(BIN)/python benchmarks/ablations.py --minutes 24  # the supplementary's k and FEM ablations on the face, equal epochs
	$(BIN)/python benchmarks/isospectral.py  # the reference recipe of Cosmo et al. against hearshape's: about 15 minutes
	$(BIN)/python benchmarks/match_poses.py  # after make demo: matching through the template with meshes in other poses

# the paper's model on a CoMA-like family, the paper's recipe and hearshape's, seen and unseen remeshers:
# about 20 minutes of spectra and 2 x 25 of training; benchmarks/recipes.py is the table of recipes tried
bench-coma: $(STAMP)
	$(BIN)/python benchmarks/coma_like.py --minutes 25
	$(BIN)/python benchmarks/refinement.py --n-train 1853 --n-test 100  # the latent refinement of its model's answers
	$(BIN)/python benchmarks/segmentation.py --family coma --n-train 1853 --n-test 100  # segmentation transfer on the face

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
