#include <gtest/gtest.h>

#include "meso/error.h"
#include "meso/params.h"

using namespace meso;

TEST(Params, ParsesNameAndTypedValues) {
    Params p = Params::parse("fur:density=0.5:res=64:color=0.1,0.2,0.3");
    EXPECT_EQ(p.name(), "fur");
    EXPECT_DOUBLE_EQ(p.get_double("density", 0, 0, 1), 0.5);
    EXPECT_EQ(p.get_int("res", 1, 1, 100), 64);
    EXPECT_EQ(p.get_vec3("color", glm::vec3(0), 0, 1), glm::vec3(0.1f, 0.2f, 0.3f));
    EXPECT_EQ(p.get_int("seed", 7, 0, 10), 7);  // default when absent
}

TEST(Params, RejectsMalformedAndOutOfRangeValues) {
    EXPECT_THROW(Params::parse("fur:density"), Error);
    EXPECT_THROW(Params::parse(":a=1"), Error);
    EXPECT_THROW(Params::parse("fur:a=1:a=2"), Error);
    Params p = Params::parse("x:n=1.5:v=abc:w=nan:big=1e400");
    EXPECT_THROW(p.get_int("n", 0, 0, 10), Error);
    EXPECT_THROW(p.get_double("v", 0, 0, 10), Error);
    EXPECT_THROW(p.get_double("w", 0, 0, 10), Error);
    EXPECT_THROW(p.get_double("big", 0, 0, 10), Error);
    EXPECT_THROW(Params::parse("x:n=11").get_int("n", 0, 0, 10), Error);
}

TEST(Params, UnknownKeyErrorListsValidKeys) {
    Params p = Params::parse("sphere:radius=1:bogus=2");
    try {
        p.check_keys({{"radius", "1", ""}, {"segments", "64", ""}});
        FAIL() << "no error";
    } catch (const Error& e) {
        std::string m = e.what();
        EXPECT_NE(m.find("bogus"), std::string::npos);
        EXPECT_NE(m.find("radius, segments"), std::string::npos);
    }
}

TEST(Params, ParseNumbersCountsExactly) {
    EXPECT_EQ(parse_numbers("1,2,3", 3, "x").size(), 3u);
    EXPECT_THROW(parse_numbers("1,2", 3, "x"), Error);
    EXPECT_THROW(parse_numbers("1,2,3,", 3, "x"), Error);
    EXPECT_THROW(parse_numbers("1,,3", 3, "x"), Error);
}
