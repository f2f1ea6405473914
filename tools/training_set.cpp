#include "tools/training_set.h"

#include <algorithm>
#include <stdexcept>

#include "datasets/stereo_dataset.h"

namespace fs = std::filesystem;

namespace stereoisp {

TrainingSet loadTrainingSet(const fs::path& data) {
    TrainingSet set;
    auto images = [](const fs::path& dir) {
        std::vector<fs::path> files;
        if (!fs::is_directory(dir)) throw std::runtime_error("training images not found: " + dir.string());
        for (const auto& entry : fs::directory_iterator(dir)) {
            const auto ext = entry.path().extension().string();
            if (ext == ".png" || ext == ".jpg" || ext == ".tif" || ext == ".bmp") files.push_back(entry.path());
        }
        std::sort(files.begin(), files.end());
        return files;
    };
    for (const char* folder : {"images/cq100", "images/wed-cdm100", "images/urban100-train"}) {
        const auto files = images(data / folder);
        for (const auto& file : files) set.train.push_back(readRgbImage(file));
        set.sources.push_back(std::string(folder) + " (" + std::to_string(files.size()) + ")");
    }
    const auto cbsd = images(data / "images/cbsd68");
    for (std::size_t i = 0; i < cbsd.size(); ++i)
        (i + 8 < cbsd.size() ? set.train : set.holdout).push_back(readRgbImage(cbsd[i]));
    set.sources.push_back("images/cbsd68 (" + std::to_string(cbsd.size() - 8) + ", last 8 held out for validation)");
    int stereo = 0;
    for (const char* scene : {"Jadeplant", "Pipes", "Shelves", "Vintage"}) {
        const auto files = findStereoScenes(data / "stereo/middlebury2014q" / scene);
        StereoScene loaded = loadStereoScene(files[0]);
        set.train.push_back(loaded.left);
        set.stereoPairs.push_back({loaded.left, loaded.right, loaded.disparity});
        ++stereo;
    }
    for (const auto& files : findStereoScenes(data / "stereo/flyingthings3d/frames_cleanpass/TRAIN")) {
        StereoScene loaded = loadStereoScene(files);
        set.train.push_back(loaded.left);
        set.stereoPairs.push_back({loaded.left, loaded.right, loaded.disparity});
        ++stereo;
    }
    set.sources.push_back("left views of stereo/middlebury2014q {Jadeplant, Pipes, Shelves, Vintage} and "
                          "flyingthings3d/frames_cleanpass/TRAIN (" + std::to_string(stereo) + ")");
    return set;
}

}  // namespace stereoisp
