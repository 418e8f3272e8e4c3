# Vision: the camera renderer and dataset export (sim/render.c, sim/dataset.c, kept
# here as $(LIB_RENDER) for duet-sim to link), the detector (C++17 OpenCV DNN behind
# vision/detector.h), duet-detector, training/eval/bench targets.

LIB_RENDER := $(B)/lib/libduet_render.a
$(LIB_RENDER): $(call objs_of,sim/render.c sim/dataset.c)
# dataset.c writes PNGs.
RENDER_LDLIBS := -lpng -lz

BINS += $(B)/bin/duet-export-dataset
$(B)/bin/duet-export-dataset: $(call objs_of,vision/tools/export_dataset_main.c) $(LIB_RENDER) $(C_LIBS)
	$(link)
$(B)/bin/duet-export-dataset: EXTRA_LDLIBS += $(RENDER_LDLIBS)
