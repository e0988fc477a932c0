# Training of the gpnet checkpoint (CPU, this 2-core machine):
#   pickstation datagen --config docs/datagen_gpnet.yaml --out out/gpnet_data --workers 2
#   pickstation train gpnet --config docs/train_gpnet.yaml --data out/gpnet_data --out out/gpnet_train
# Every field is documented in perception/training/gpnet_train.py (GPNetTrainConfig),
# perception/training/gpnet_data.py (GPNetDataConfig) and perception/detectors/gpnet/config.py.
net: {resolution: 10, side: 0.22}
data: {points: 1024, positives: 48}
epochs: 12
clouds_per_batch: 8
optimizer: adamw
lr: 0.001
seed: 0
device: cpu
