// viz/: scenes, the panel camera, PNG contact sheets and GIFs (decoded back with libgd), the
// viewer page's JSON and HTML, and writing by extension.
#include <gd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include "gtest/gtest.h"
#include "model/data/skeleton.h"
#include "model/util/file.h"
#include "model/util/json.h"
#include "viz/render.h"
#include "viz/scene.h"
#include "viz/viewer.h"
#include "viz/write.h"

namespace mixmatch::viz {
namespace {

// A T-pose-like SBU15 figure at x0 facing +x or -x, its right hand raised by `raise` metres
// times t / T: two people facing each other 1.2 m apart, the follower's arm moving.
Frames Person(int T, float x0, float raise) {
  // Offsets of the 15 SBU joints (HEAD NECK TORSO L_SHOULDER L_ELBOW L_HAND R_SHOULDER R_ELBOW
  // R_HAND L_HIP L_KNEE L_FOOT R_HIP R_KNEE R_FOOT) in the body's frame (z sideways).
  const float pose[15][3] = {{0, 1.65f, 0},     {0, 1.5f, 0},      {0, 1.2f, 0},
                             {0, 1.45f, 0.2f},  {0, 1.2f, 0.25f},  {0, 0.95f, 0.25f},
                             {0, 1.45f, -0.2f}, {0, 1.2f, -0.25f}, {0, 0.95f, -0.25f},
                             {0, 0.95f, 0.1f},  {0, 0.5f, 0.1f},   {0, 0.05f, 0.1f},
                             {0, 0.95f, -0.1f}, {0, 0.5f, -0.1f},  {0, 0.05f, -0.1f}};
  Frames f(T, 45);
  for (int t = 0; t < T; ++t) {
    for (int j = 0; j < 15; ++j) {
      f(t, 3 * j) = x0 + pose[j][0];
      f(t, 3 * j + 1) = pose[j][1];
      f(t, 3 * j + 2) = 3.0f + pose[j][2];
    }
    f(t, 3 * 8 + 1) += raise * t / std::max(1, T - 1);  // R_HAND
    f(t, 3 * 8) += 0.3f * raise * t / std::max(1, T - 1);
  }
  return f;
}

Scene TwoPeople(int T, int followers = 1) {
  Scene s;
  s.title = "shaking_hands=1";
  s.joint_names = Skeleton::Sbu15().joint_names();
  s.parents = Skeleton::Sbu15().parents();
  s.fps = 15;
  s.leader = Person(T, -0.6f, 0);
  for (int k = 0; k < followers; ++k) {
    s.followers.push_back({"follower " + std::to_string(k), Person(T, 0.6f, 0.6f + 0.2f * k),
                           k == 0 ? kRealFollowerColor : kFollowerColor});
  }
  return s;
}

struct GdImage {
  gdImagePtr im = nullptr;
  ~GdImage() {
    if (im != nullptr) gdImageDestroy(im);
  }
};

// Pixels of image (x0..x1) x (y0..y1) within 40 of color in every channel.
int Count(gdImagePtr im, const Rgb& c, int x0, int y0, int x1, int y1) {
  int n = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      const int p = gdImageGetPixel(im, x, y);
      const int r = gdImageRed(im, p), g = gdImageGreen(im, p), b = gdImageBlue(im, p);
      if (std::abs(r - c[0]) < 40 && std::abs(g - c[1]) < 40 && std::abs(b - c[2]) < 40) ++n;
    }
  }
  return n;
}

// Image descriptors (frames) in a GIF file: walks the block structure.
int GifFrames(const std::string& gif) {
  if (gif.size() < 13 || gif.compare(0, 6, "GIF89a") != 0) return -1;
  size_t i = 13;
  const unsigned char flags = static_cast<unsigned char>(gif[10]);
  if (flags & 0x80) i += 3u * (1u << ((flags & 7) + 1));
  auto skip_blocks = [&]() {
    while (i < gif.size()) {
      const size_t n = static_cast<unsigned char>(gif[i++]);
      if (n == 0) return;
      i += n;
    }
  };
  int frames = 0;
  while (i < gif.size()) {
    const unsigned char b = static_cast<unsigned char>(gif[i++]);
    if (b == 0x3B) return frames;  // trailer
    if (b == 0x21) {               // extension: label, then sub-blocks
      ++i;
      skip_blocks();
    } else if (b == 0x2C) {  // image: descriptor, optional local table, LZW size, sub-blocks
      const unsigned char f = static_cast<unsigned char>(gif[i + 8]);
      i += 9;
      if (f & 0x80) i += 3u * (1u << ((f & 7) + 1));
      ++i;
      skip_blocks();
      ++frames;
    } else {
      return -2;
    }
  }
  return -3;
}

TEST(Scene, ValidateNamesWhatIsWrong) {
  Scene s = TwoPeople(5);
  EXPECT_TRUE(ValidateScene(s).ok());
  Scene bad = s;
  bad.followers[0].frames = Frames::Zero(4, 45);
  EXPECT_NE(ValidateScene(bad).message().find("follower \"follower 0\" has 4 x 45"),
            std::string::npos)
      << ValidateScene(bad);
  bad = s;
  bad.leader(2, 7) = std::nanf("");
  EXPECT_NE(ValidateScene(bad).message().find("non-finite"), std::string::npos);
  bad = s;
  bad.parents[3] = 15;
  EXPECT_NE(ValidateScene(bad).message().find("parent 15"), std::string::npos);
  bad = s;
  bad.leader = Frames(0, 45);
  EXPECT_FALSE(ValidateScene(bad).ok());
  bad = s;
  bad.fps = 0;
  EXPECT_FALSE(ValidateScene(bad).ok());
}

TEST(Scene, FromClipsTakesEachFollowerAndChecksTheLeader) {
  MotionClip a, b;
  a.joint_names = b.joint_names = Skeleton::Sbu15().joint_names();
  a.fps = b.fps = 30;
  a.leader = b.leader = Person(6, -0.6f, 0);
  a.follower = Person(6, 0.6f, 0.5f);
  b.follower = Person(6, 0.6f, -0.5f);
  auto s = SceneFromClips({{"a.json", a}, {"b.json", b, kRealFollowerColor}}, "mix");
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->followers.size(), 2u);
  EXPECT_EQ(s->followers[1].name, "b.json");
  EXPECT_EQ(s->followers[1].color, kRealFollowerColor);
  EXPECT_EQ(s->fps, 30);
  EXPECT_EQ(SceneBones(*s).size(), 14u);  // SBU15's bones although the clips carry no parents
  b.leader = Person(7, -0.6f, 0);
  auto bad = SceneFromClips({{"a.json", a}, {"b.json", b}}, "mix");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("b.json: its leader (7 frames"), std::string::npos)
      << bad.status();
}

TEST(PanelCamera, FramesEveryJointAndShowsThePeopleSideBySide) {
  const Scene s = TwoPeople(10);
  const PanelCamera cam = PanelCamera::Fit(s, 320, 240);
  double lx = 0, fx = 0;
  for (const Frames* f : {&s.leader, &s.followers[0].frames}) {
    for (int t = 0; t < f->rows(); ++t) {
      for (int j = 0; j < 15; ++j) {
        double x, y;
        ASSERT_TRUE(cam.Project((*f)(t, 3 * j), (*f)(t, 3 * j + 1), (*f)(t, 3 * j + 2), &x, &y));
        EXPECT_GE(x, 0);
        EXPECT_LE(x, 320);
        EXPECT_GE(y, 0);
        EXPECT_LE(y, 240);
        (f == &s.leader ? lx : fx) += x;
      }
    }
  }
  // The people stand apart on screen (not one behind the other): more than a quarter panel.
  EXPECT_GT(std::abs(lx - fx) / (10 * 15), 80);
  // Head above the feet (y down).
  double hy, fy, x;
  cam.Project(s.leader(0, 0), s.leader(0, 1), s.leader(0, 2), &x, &hy);
  cam.Project(s.leader(0, 33), s.leader(0, 34), s.leader(0, 35), &x, &fy);
  EXPECT_LT(hy, fy - 60);
}

TEST(Render, ContactSheetHasARowPerFollowerWithBothColours) {
  const Scene s = TwoPeople(12, 2);
  RenderOptions o;
  o.panel_width = 160;
  o.panel_height = 160;
  o.columns = 4;
  auto png = RenderContactSheet(s, o);
  ASSERT_TRUE(png.ok()) << png.status();
  ASSERT_GT(png->size(), 8u);
  EXPECT_EQ(png->compare(0, 8, "\x89PNG\r\n\x1a\n"), 0);
  GdImage im{gdImageCreateFromPngPtr(static_cast<int>(png->size()), png->data())};
  ASSERT_NE(im.im, nullptr);
  EXPECT_EQ(gdImageSX(im.im), 4 * 160);
  EXPECT_EQ(gdImageSY(im.im), 2 * 160);
  for (int row = 0; row < 2; ++row) {
    for (int col = 0; col < 4; ++col) {
      const int x0 = col * 160, y0 = row * 160;
      EXPECT_GT(Count(im.im, kLeaderColor, x0, y0, x0 + 160, y0 + 160), 100) << row << " " << col;
      EXPECT_GT(Count(im.im, s.followers[row].color, x0, y0, x0 + 160, y0 + 160), 100)
          << row << " " << col;
    }
  }
  // Row 0 is the real follower (green) only, row 1 the generated one (orange) only.
  EXPECT_EQ(Count(im.im, kFollowerColor, 0, 20, 640, 160), 0);
  EXPECT_EQ(Count(im.im, kRealFollowerColor, 0, 180, 640, 320), 0);
}

TEST(Render, ContactSheetColumnsShowTheMotion) {
  const Scene s = TwoPeople(12);
  RenderOptions o;
  o.panel_width = o.panel_height = 160;
  o.columns = 2;
  auto png = RenderContactSheet(s, o);
  ASSERT_TRUE(png.ok());
  GdImage im{gdImageCreateFromPngPtr(static_cast<int>(png->size()), png->data())};
  ASSERT_NE(im.im, nullptr);
  // Between the first and the last frame the follower's hand rises and the leader stands still:
  // the follower's pixels differ between the two columns, the leader's hardly (only where the
  // follower's arm crosses it; below the caption band).
  auto differ = [&](const Rgb& c) {
    int n = 0;
    for (int y = 20; y < 160; ++y) {
      for (int x = 0; x < 160; ++x) {
        n += (Count(im.im, c, x, y, x + 1, y + 1) > 0) !=
             (Count(im.im, c, 160 + x, y, 161 + x, y + 1) > 0);
      }
    }
    return n;
  };
  const int follower = differ(kRealFollowerColor), leader = differ(kLeaderColor);
  EXPECT_GT(follower, 50);
  EXPECT_LT(leader, follower / 4);
}

TEST(Render, GifHasEveryFrameAtTheCappedRate) {
  Scene s = TwoPeople(30, 2);
  RenderOptions o;
  o.panel_width = o.panel_height = 96;
  auto gif = RenderGif(s, o);
  ASSERT_TRUE(gif.ok()) << gif.status();
  EXPECT_EQ(GifFrames(*gif), 30);
  GdImage im{gdImageCreateFromGifPtr(static_cast<int>(gif->size()), gif->data())};
  ASSERT_NE(im.im, nullptr);
  EXPECT_EQ(gdImageSX(im.im), 2 * 96);
  EXPECT_EQ(gdImageSY(im.im), 96);
  EXPECT_GT(Count(im.im, kLeaderColor, 0, 0, 96, 96), 30);
  EXPECT_GT(Count(im.im, kRealFollowerColor, 0, 0, 96, 96), 30);
  EXPECT_GT(Count(im.im, kFollowerColor, 96, 0, 192, 96), 30);
  s.fps = 90;  // every 4th frame at 22.5 fps
  gif = RenderGif(s, o);
  ASSERT_TRUE(gif.ok());
  EXPECT_EQ(GifFrames(*gif), 8);
}

TEST(Render, RejectsBadOptionsAndScenes) {
  Scene s = TwoPeople(3);
  RenderOptions o;
  o.panel_width = 10;
  EXPECT_EQ(RenderContactSheet(s, o).status().code(), absl::StatusCode::kInvalidArgument);
  o = {};
  o.gif_max_fps = 0;
  EXPECT_EQ(RenderGif(s, o).status().code(), absl::StatusCode::kInvalidArgument);
  s.followers[0].frames(0, 0) = INFINITY;
  EXPECT_EQ(RenderGif(s).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Render, LeaderAloneIsOnePanel) {
  Scene s = TwoPeople(4);
  s.followers.clear();
  RenderOptions o;
  o.panel_width = o.panel_height = 100;
  o.columns = 3;
  auto png = RenderContactSheet(s, o);
  ASSERT_TRUE(png.ok()) << png.status();
  GdImage im{gdImageCreateFromPngPtr(static_cast<int>(png->size()), png->data())};
  ASSERT_NE(im.im, nullptr);
  EXPECT_EQ(gdImageSY(im.im), 100);
  EXPECT_GT(Count(im.im, kLeaderColor, 0, 0, 300, 100), 50);
}

TEST(Viewer, SceneJsonCarriesTheMotionAndCannotCloseItsScript) {
  Scene s = TwoPeople(3);
  s.followers[0].name = "</script><b>x</b>";
  const std::string text = SceneJson(s);
  EXPECT_EQ(text.find("</"), std::string::npos);
  auto j = Json::Parse(text);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->find("frames")->as_number(), 3);
  EXPECT_EQ(j->find("joints")->items().size(), 15u);
  EXPECT_EQ(j->find("bones")->items().size(), 14u);
  EXPECT_EQ(j->find("leader")->items().size(), 3u * 45);
  const Json& f = j->find("followers")->items()[0];
  EXPECT_EQ(f.find("name")->as_string(), "</script><b>x</b>");
  EXPECT_EQ(f.find("color")->as_string(), "#16a34a");
  // Tolerance: the page holds positions with 3 decimals (viz/viewer.h): 1e-3
  EXPECT_NEAR(f.find("frames")->items()[3 * 8 + 1].as_number(), s.followers[0].frames(0, 25), 1e-3);
}

TEST(Viewer, PageEmbedsItsScriptAndTheScene) {
  const Scene s = TwoPeople(3);
  auto html = ViewerHtml(s);
  if (!ViewerAvailable()) {
    EXPECT_EQ(html.status().code(), absl::StatusCode::kFailedPrecondition);
    GTEST_SKIP() << "this build has no viewer script (viz/web/node_modules missing)";
  }
  ASSERT_TRUE(html.ok()) << html.status();
  EXPECT_EQ(html->find("@SCENE_JSON@"), std::string::npos);
  EXPECT_EQ(html->find("@VIEWER_JS@"), std::string::npos);
  EXPECT_NE(html->find(SceneJson(s)), std::string::npos);
  EXPECT_NE(html->find("mixmatchViewer"), std::string::npos);
  for (const char* remote : {"src=\"http", "href=\"http", "<link", "import(\"http"}) {
    EXPECT_EQ(html->find(remote), std::string::npos) << remote << ": nothing loads at run time";
  }
  EXPECT_GT(html->size(), 100000u);  // three.js is inside
}

TEST(Write, ChoosesTheFormatByExtension) {
  const std::string dir = ::testing::TempDir();
  const Scene s = TwoPeople(4);
  RenderOptions o;
  o.panel_width = o.panel_height = 80;
  ASSERT_TRUE(WritePicture(dir + "/x.PNG", s, o).ok());
  ASSERT_TRUE(WritePicture(dir + "/x.gif", s, o).ok());
  EXPECT_EQ(ReadFileToString(dir + "/x.PNG")->compare(0, 4, "\x89PNG"), 0);
  EXPECT_EQ(ReadFileToString(dir + "/x.gif")->compare(0, 6, "GIF89a"), 0);
  EXPECT_TRUE(IsPicturePath("a/b.html"));
  EXPECT_FALSE(IsPicturePath("a/b.json"));
  const absl::Status bad = WritePicture(dir + "/x.jpg", s, o);
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("x.jpg: a picture must end in .png, .gif or .html"),
            std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(dir + "/x.jpg"));
}

}  // namespace
}  // namespace mixmatch::viz
