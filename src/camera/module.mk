# duet-camera (src/camera): RealSense capture in Python on Intel's SDK (pyrealsense2),
# in its own pinned venv build/venv-camera (`make deps` -> camera-venv). build/bin/duet-camera
# is the launcher script (src/camera/duet-camera); the Python sources stay in src/camera.
BINS += $(B)/bin/duet-camera
$(B)/bin/duet-camera: src/camera/duet-camera $(LCM_STAMP)
	@mkdir -p $(@D)
	cp $< $@

CAMERA_VENV := $(B)/venv-camera
.PHONY: camera-venv eval-camera
camera-venv: $(CAMERA_VENV)/.stamp
$(CAMERA_VENV)/.stamp: src/camera/requirements.txt
	@$(PYTHON) -m venv $(CAMERA_VENV)
	@$(CAMERA_VENV)/bin/pip install -q --disable-pip-version-check -r src/camera/requirements.txt
	@touch $@

# Alignment of depth to colour on the SDK's software device (src/camera/eval_camera.py).
eval-camera: deps
	@$(MAKE) --no-print-directory $(B)/bin/duet-camera
	@$(CAMERA_VENV)/bin/python src/camera/eval_camera.py
