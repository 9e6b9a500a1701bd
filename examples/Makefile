# Builds the example controller against the committed generated model and runtime_c,
# using the model's own generated Makefile for its library.
#   make            build ./controller and ./stream
#   make run        run the controller
# CC and CFLAGS may be overridden (e.g. CFLAGS="-O1 -g -fsanitize=address,undefined").
CC ?= cc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
LDLIBS ?= -lm
MODEL = ../generated/thesis-3dof
RT = ../runtime_c
RT_SRC = $(RT)/mg_linalg.c $(RT)/mg_svd.c $(RT)/mg_sdre.c $(RT)/mg_mtip.c $(RT)/mg_rigid.c \
         $(RT)/mg_ff.c $(RT)/mg_loop.c $(RT)/mg_sim.c $(RT)/mg_equil.c
CPPFLAGS = -I$(MODEL) -I$(RT)

all: controller

$(MODEL)/libthesis_3dof.a:
	$(MAKE) -C $(MODEL) CC="$(CC)" CFLAGS="$(CFLAGS)" libthesis_3dof.a

controller: controller.c $(RT_SRC) $(MODEL)/libthesis_3dof.a
	$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ controller.c $(RT_SRC) $(MODEL)/libthesis_3dof.a $(LDLIBS)

run: controller
	./controller

clean:
	rm -f controller
	$(MAKE) -C $(MODEL) clean

.PHONY: all run clean
