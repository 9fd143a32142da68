"""The CycleGAN of the dataset paper (section IV, eqs. 8-11): networks, history pool, losses.

H is the domain of one event representation (C channels), Z the domain of depth (1 channel),
both scaled to [-1, 1]. The architecture is that of the CycleGAN reference (Zhu et al. 2017,
pytorch-CycleGAN-and-pix2pix): ResNet generators with instance norm and reflection padding,
70x70 PatchGAN discriminators (with ``n_layers_d=3``), least-squares GAN loss, a history pool
of 50 generated images per discriminator, N(0, 0.02) initialisation.

Identity loss (eq. 10) needs G_H->Z(z) and G_Z->H(h), i.e. each generator fed an image of the
other domain. The reference refuses identity when the channel counts differ (it asserts
``input_nc == output_nc``). Our depth has 1 channel and RGB, Tencode and the voxel grid have
3 or B, so with ``identity_mismatch="map"`` (the default) the image is mapped to the
generator's channel count first: depth is repeated over the C channels, and a C-channel input
is averaged to one channel; the loss compares the output with the unmapped image. With
``identity_mismatch="skip"`` the term is dropped for those modalities, as the reference would.
For 1-channel modalities (acc, BEHI, SAE, EROS) both choices give the reference's identity loss.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


def init_weights(net: nn.Module, gain: float = 0.02) -> None:
    """N(0, gain) for convolutions, N(1, gain) for norm scales, as the reference does."""
    for m in net.modules():
        if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
            nn.init.normal_(m.weight, 0.0, gain)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.InstanceNorm2d) and m.weight is not None:
            nn.init.normal_(m.weight, 1.0, gain)
            nn.init.zeros_(m.bias)


def _norm(channels: int) -> nn.Module:
    # The reference's "instance" norm: no affine parameters, no running statistics.
    return nn.InstanceNorm2d(channels, affine=False, track_running_stats=False)


class ResnetBlock(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.block = nn.Sequential(
            nn.ReflectionPad2d(1), nn.Conv2d(dim, dim, 3, bias=True), _norm(dim), nn.ReLU(True),
            nn.ReflectionPad2d(1), nn.Conv2d(dim, dim, 3, bias=True), _norm(dim),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.block(x)


class ResnetGenerator(nn.Module):
    """c7s1-ngf, two stride-2 downsamplings, ``n_blocks`` residual blocks, two upsamplings, tanh.

    Input height and width must be multiples of 4 (two downsamplings and back).
    """

    def __init__(self, in_nc: int, out_nc: int, ngf: int = 64, n_blocks: int = 9) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.ReflectionPad2d(3), nn.Conv2d(in_nc, ngf, 7, bias=True),
                                   _norm(ngf), nn.ReLU(True)]
        for i in range(2):
            mult = 2 ** i
            layers += [nn.Conv2d(ngf * mult, ngf * mult * 2, 3, stride=2, padding=1, bias=True),
                       _norm(ngf * mult * 2), nn.ReLU(True)]
        layers += [ResnetBlock(ngf * 4) for _ in range(n_blocks)]
        for i in range(2):
            mult = 2 ** (2 - i)
            layers += [nn.ConvTranspose2d(ngf * mult, ngf * mult // 2, 3, stride=2, padding=1,
                                          output_padding=1, bias=True),
                       _norm(ngf * mult // 2), nn.ReLU(True)]
        layers += [nn.ReflectionPad2d(3), nn.Conv2d(ngf, out_nc, 7), nn.Tanh()]
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)


class NLayerDiscriminator(nn.Module):
    """PatchGAN: with ``n_layers=3`` each output value sees a 70x70 input patch."""

    def __init__(self, in_nc: int, ndf: int = 64, n_layers: int = 3) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(in_nc, ndf, 4, stride=2, padding=1),
                                   nn.LeakyReLU(0.2, True)]
        mult = 1
        for n in range(1, n_layers):
            prev, mult = mult, min(2 ** n, 8)
            layers += [nn.Conv2d(ndf * prev, ndf * mult, 4, stride=2, padding=1, bias=True),
                       _norm(ndf * mult), nn.LeakyReLU(0.2, True)]
        prev, mult = mult, min(2 ** n_layers, 8)
        layers += [nn.Conv2d(ndf * prev, ndf * mult, 4, stride=1, padding=1, bias=True),
                   _norm(ndf * mult), nn.LeakyReLU(0.2, True),
                   nn.Conv2d(ndf * mult, 1, 4, stride=1, padding=1)]
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x)


class ImagePool:
    """History of generated images (Shrivastava et al.), 50 by default as in the reference.

    Until full, each new image is stored and returned; then each image is, with probability
    1/2, swapped for a random stored one (the stored one is returned), else returned as is.
    The random draws come from the pool's own generator, so training is reproducible and the
    pool's state can be checkpointed.
    """

    def __init__(self, size: int, seed: int) -> None:
        self.size = size
        self.images: list[torch.Tensor] = []
        self.rng = np.random.default_rng(seed)

    def query(self, images: torch.Tensor) -> torch.Tensor:
        if self.size == 0:
            return images
        out = []
        for image in images.detach():
            image = image.unsqueeze(0)
            if len(self.images) < self.size:
                self.images.append(image.clone())
                out.append(image)
            elif self.rng.random() < 0.5:
                k = int(self.rng.integers(self.size))
                out.append(self.images[k].clone())
                self.images[k] = image.clone()
            else:
                out.append(image)
        return torch.cat(out, 0)

    def state_dict(self) -> dict:
        return {"images": [t.cpu() for t in self.images], "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict, device: torch.device) -> None:
        self.images = [t.to(device) for t in state["images"]]
        self.rng.bit_generator.state = state["rng"]


def lsgan_loss(prediction: torch.Tensor, real: bool) -> torch.Tensor:
    """Least-squares GAN loss (eq. 8): mean (D(x) - 1)^2 for real targets, D(x)^2 for fake."""
    target = torch.ones_like(prediction) if real else torch.zeros_like(prediction)
    return torch.mean((prediction - target) ** 2)


def map_channels(x: torch.Tensor, channels: int) -> torch.Tensor:
    """Bring ``x`` to ``channels`` channels for the identity loss: repeat one, or average many."""
    c = x.shape[1]
    if c == channels:
        return x
    if c == 1:
        return x.expand(-1, channels, -1, -1)
    if channels == 1:
        return x.mean(dim=1, keepdim=True)
    raise ValueError(f"cannot map {c} channels to {channels}")


class CycleGAN:
    """G_H->Z, G_Z->H, D_Z, D_H with their two Adam optimizers and history pools.

    ``options`` keys: ngf, ndf, n_blocks, n_layers_d, pool_size, lr_g, lr_d, beta1, beta2,
    lambda_cyc, lambda_id, identity_mismatch. As in the reference, lambda_id scales the cycle
    weight: the identity terms weigh ``lambda_cyc * lambda_id``.
    """

    def __init__(self, in_nc: int, options: dict, device: torch.device, seed: int) -> None:
        o = options
        self.in_nc, self.options, self.device = in_nc, options, device
        self.G_hz = ResnetGenerator(in_nc, 1, o["ngf"], o["n_blocks"]).to(device)
        self.G_zh = ResnetGenerator(1, in_nc, o["ngf"], o["n_blocks"]).to(device)
        self.D_z = NLayerDiscriminator(1, o["ndf"], o["n_layers_d"]).to(device)
        self.D_h = NLayerDiscriminator(in_nc, o["ndf"], o["n_layers_d"]).to(device)
        for net in self.nets.values():
            init_weights(net)
        betas = (o["beta1"], o["beta2"])
        self.opt_g = torch.optim.Adam([*self.G_hz.parameters(), *self.G_zh.parameters()],
                                      lr=o["lr_g"], betas=betas)
        self.opt_d = torch.optim.Adam([*self.D_z.parameters(), *self.D_h.parameters()],
                                      lr=o["lr_d"], betas=betas)
        self.pool_z = ImagePool(o["pool_size"], seed + 1)
        self.pool_h = ImagePool(o["pool_size"], seed + 2)
        self.use_identity = o["lambda_id"] > 0 and (
            in_nc == 1 or o["identity_mismatch"] == "map")

    @property
    def nets(self) -> dict[str, nn.Module]:
        return {"G_hz": self.G_hz, "G_zh": self.G_zh, "D_z": self.D_z, "D_h": self.D_h}

    def train_step(self, h: torch.Tensor, z: torch.Tensor) -> dict[str, float]:
        """One optimisation step of eq. 11 on a batch; returns the loss terms."""
        lam_cyc, lam_id = self.options["lambda_cyc"], self.options["lambda_id"]
        for net in self.nets.values():
            net.train()
        fake_z = self.G_hz(h)
        rec_h = self.G_zh(fake_z)
        fake_h = self.G_zh(z)
        rec_z = self.G_hz(fake_h)

        # Generators, with the discriminators frozen.
        for d in (self.D_z, self.D_h):
            d.requires_grad_(False)
        self.opt_g.zero_grad(set_to_none=True)
        adv_hz = lsgan_loss(self.D_z(fake_z), True)
        adv_zh = lsgan_loss(self.D_h(fake_h), True)
        cyc = torch.mean(torch.abs(rec_h - h)) + torch.mean(torch.abs(rec_z - z))
        if self.use_identity:
            idt = (torch.mean(torch.abs(self.G_hz(map_channels(z, self.in_nc)) - z))
                   + torch.mean(torch.abs(self.G_zh(map_channels(h, 1)) - h)))
        else:
            idt = torch.zeros((), device=self.device)
        loss_g = adv_hz + adv_zh + lam_cyc * cyc + lam_cyc * lam_id * idt
        loss_g.backward()
        self.opt_g.step()

        # Discriminators, on real images and on pooled (detached) fakes.
        for d in (self.D_z, self.D_h):
            d.requires_grad_(True)
        self.opt_d.zero_grad(set_to_none=True)
        pooled_z = self.pool_z.query(fake_z)
        pooled_h = self.pool_h.query(fake_h)
        loss_dz = 0.5 * (lsgan_loss(self.D_z(z), True) + lsgan_loss(self.D_z(pooled_z), False))
        loss_dh = 0.5 * (lsgan_loss(self.D_h(h), True) + lsgan_loss(self.D_h(pooled_h), False))
        (loss_dz + loss_dh).backward()
        self.opt_d.step()
        terms = {"g_total": loss_g, "g_adv_hz": adv_hz, "g_adv_zh": adv_zh, "cycle": cyc,
                 "identity": idt, "d_z": loss_dz, "d_h": loss_dh}
        return {k: v.item() for k, v in terms.items()}

    @torch.no_grad()
    def predict(self, h: torch.Tensor) -> torch.Tensor:
        """G_H->Z in inference mode (instance norm has no running statistics to switch)."""
        self.G_hz.eval()
        return self.G_hz(h)

    def state_dict(self) -> dict:
        return {"nets": {k: v.state_dict() for k, v in self.nets.items()},
                "opt_g": self.opt_g.state_dict(), "opt_d": self.opt_d.state_dict(),
                "pool_z": self.pool_z.state_dict(), "pool_h": self.pool_h.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        for k, net in self.nets.items():
            net.load_state_dict(state["nets"][k])
        self.opt_g.load_state_dict(state["opt_g"])
        self.opt_d.load_state_dict(state["opt_d"])
        self.pool_z.load_state_dict(state["pool_z"], self.device)
        self.pool_h.load_state_dict(state["pool_h"], self.device)
