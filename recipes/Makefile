# Incremental builds with bakery's depfile (GNU make).
#   make -C recipes            bakes demo.yaml when the recipe or an input changed
#   make -C recipes            again: nothing to do
# bakery also skips up-to-date products itself, so a rebuild bakes only what changed.
BAKERY ?= bakery

all: out/demo.stamp

out/demo.stamp:
	$(BAKERY) bake demo.yaml --depfile out/demo.d --depfile-target out/demo.stamp -q
	@touch $@

clean:
	rm -rf out .*.bakery-state.json .*.bakery-state.json.bad .*.bakery-state.json.lock \
		.*.bakery-state.json.journal

.PHONY: all clean

-include out/demo.d
