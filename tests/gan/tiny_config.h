// A training config small enough to train a few epochs in well under a second (two synthetic
// classes, tiny layers): for the gan and serving tests.
#ifndef MIXMATCH_TESTS_GAN_TINY_CONFIG_H_
#define MIXMATCH_TESTS_GAN_TINY_CONFIG_H_

#include "model/gan/train_config.h"

namespace mixmatch::testing {

inline gan::TrainConfig TinyTrainConfig() {
  gan::TrainConfig c;
  c.class_ids = {1, 2};
  c.generator.num_classes = 2;
  c.generator.stream_hidden = 4;
  c.generator.stream_dense_extra = 4;
  c.generator.attention_units = 8;
  c.discriminator.num_classes = 2;
  c.discriminator.hidden = 6;
  c.discriminator.max_frames = 24;
  c.batch_size = 8;
  c.learning_rate = 3e-3f;
  c.seed = 5;
  return c;
}

}  // namespace mixmatch::testing

#endif  // MIXMATCH_TESTS_GAN_TINY_CONFIG_H_
